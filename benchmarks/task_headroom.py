"""How much better than the hand-written rules any policy can do on `tag` and `tradeoff` (docs/results.md).

``python benchmarks/task_headroom.py [--landscape docs/data/tag_landscape.csv] [--episodes 200]
[--out docs/data/task_headroom.csv]``
``python benchmarks/task_headroom.py --on-env [--seed 1000] [--episodes 10] [--out ...]``

On the quasi-steady surrogate of each task (each step's thrust, input power and harvest are those of
the steady cycle of its command on the accurate fidelity's landscape, ``benchmarks/tag_landscape.py``;
the task's schedule, store and reward are the task's own code, :mod:`piezotail_env.tasks`):

* ``tradeoff``: the price is observed one step ahead and the surrogate has no dynamics, so the best
  gait at each step's price is the optimal policy.
* ``tag``: an oracle that knows the whole load schedule plans the gaits by dynamic programming over
  the stored energy (801 levels, linear interpolation, then the plan is replayed through the task's
  exact store). No policy that sees only the state of charge can do better, up to the energy grid.
  The load-aware policy (:class:`TagLoadAware`) knows the current load and how long it has held, not
  the future ones: what a policy with a memory of the store's changes could reach.

Both choose among the landscape's 72 gaits at R_opt plus 13 Hz gaits interpolated every 0.25 deg,
the amplitudes the rules use. The rules (:mod:`agents.rules`) and the best constant gait run on the
same seeded surrogate episodes. The surrogate leaves out the transients between gaits (which cost a
policy that changes gait often), so the gaps are estimates of the headroom, not bounds on the env.

``--on-env`` runs the surrogate's load-aware policy on the env itself (the accurate fidelity, the
``tag`` task), told the hidden load by the task each step, against the rule on the same seeded
episodes: the headroom that a policy inferring the load can have on the env, transients included.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from scipy import stats

import piezotail_env as pt
from agents.rules import tag_gait
from piezotail_env.tasks import RewardScales, TagTask, TradeoffTask

EPISODE_STEPS = 64
ENERGY_LEVELS = 801


def load_gaits(path: Path) -> dict[str, np.ndarray]:
    """The landscape's gaits plus 13 Hz gaits interpolated in amplitude every 0.25 deg."""
    with path.open() as fh:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]
    keys = ("pitch_amplitude_deg", "frequency_hz", "thrust_n", "input_power_w", "harvested_power_w")
    gaits = {k: [r[k] for r in rows] for k in keys}
    top = sorted((r for r in rows if r["frequency_hz"] == 13.0), key=lambda r: r["pitch_amplitude_deg"])
    amps = np.array([r["pitch_amplitude_deg"] for r in top])
    for a in np.arange(amps[0], amps[-1] + 1e-9, 0.25):
        if np.any(np.isclose(amps, a)):
            continue
        gaits["pitch_amplitude_deg"].append(float(a))
        gaits["frequency_hz"].append(13.0)
        for k in keys[2:]:
            gaits[k].append(float(np.interp(a, amps, [r[k] for r in top])))
    return {k: np.array(v) for k, v in gaits.items()}


def scales() -> RewardScales:
    cfg = pt.TailConfig()
    t_ref = 0.5 * cfg.fluid_density * cfg.freestream_speed_m_s**2 * cfg.span_m * cfg.chord_m
    return RewardScales(thrust_n=t_ref, power_w=t_ref * cfg.freestream_speed_m_s, harvest_w=1e-2)


def nearest_gait(gaits: dict[str, np.ndarray], amplitude_deg: float, frequency_hz: float) -> int:
    """Index of the gait closest to a command (the rules' commands are on the gait set)."""
    d = np.abs(gaits["pitch_amplitude_deg"] - amplitude_deg) + 10.0 * np.abs(
        gaits["frequency_hz"] - frequency_hz
    )
    return int(np.argmin(d))


# ---------------------------------------------------------------------------- tradeoff
def tradeoff_episodes(gaits, episodes: int, s: RewardScales) -> dict[str, np.ndarray]:
    """Returns per episode of the optimal policy, the price rule and the best constant gait."""
    swim = gaits["thrust_n"] / s.thrust_n - 0.2 * gaits["input_power_w"] / s.power_w
    harvest = gaits["harvested_power_w"] / s.harvest_w
    prices = []
    for seed in range(episodes):
        rng, task = np.random.default_rng(seed), TradeoffTask()
        task.reset(rng)
        lam = []
        for _ in range(EPISODE_STEPS):
            lam.append(task.observation())
            task.after_step(rng)
        prices.append(lam)
    lam = np.array(prices)  # (episodes, steps)
    reward = swim[None, None, :] + lam[:, :, None] * harvest[None, None, :]  # (episodes, steps, gaits)
    optimal = reward.max(axis=2).sum(axis=1)
    constant = reward.sum(axis=1).mean(axis=0)
    best_c = int(np.argmax(constant))

    def rule_gait(p: float) -> int:
        if p < 0.015:
            return nearest_gait(gaits, 10.0, 4.0)
        return nearest_gait(gaits, min(12.0, max(6.0, 6.0 + 25.0 * (p - 0.04))), 13.0)

    rule = np.array([[reward[e, n, rule_gait(lam[e, n])] for n in range(EPISODE_STEPS)]
                     for e in range(episodes)])  # fmt: skip
    return {"optimal": optimal, "rule": rule.sum(axis=1), "best constant": reward[:, :, best_c].sum(axis=1)}


# ---------------------------------------------------------------------------- tag
def _tag_step(task: TagTask, gaits, g: int, s: RewardScales) -> float:
    stats = {"harvested_power_w": gaits["harvested_power_w"][g], "duration_s": 1.0 / gaits["frequency_hz"][g],
             "thrust_n": gaits["thrust_n"][g], "input_power_w": gaits["input_power_w"][g]}  # fmt: skip
    r, _ = task.reward(stats, 0.0, s)
    return r


class TagOracle:
    """The gaits that maximise the return of a tag episode whose load schedule ``loads`` is known:
    value tables V[n](E) on :data:`ENERGY_LEVELS` stored-energy levels, by backward induction."""

    def __init__(self, loads: np.ndarray, gaits, task: TagTask, s: RewardScales) -> None:
        self.loads, self.gaits = loads, gaits
        self.e_max, self.flat_weight = task.store_capacity_j, task.flat_weight
        self.levels = np.linspace(0.0, self.e_max, ENERGY_LEVELS)
        self.dur = 1.0 / gaits["frequency_hz"]
        self.swim = (task.thrust_weight * gaits["thrust_n"] / s.thrust_n
                     - task.effort_weight * gaits["input_power_w"] / s.power_w)  # fmt: skip
        self.values = np.zeros((len(loads) + 1, ENERGY_LEVELS))
        for n in range(len(loads) - 1, -1, -1):
            self.values[n] = np.max(self._q(n, self.levels[:, None]), axis=1)

    def _q(self, n: int, energy: np.ndarray) -> np.ndarray:
        need = self.loads[n] * self.dur
        e = energy + self.gaits["harvested_power_w"] * self.dur - need
        uncovered = np.maximum(0.0, -e) / need
        nxt = np.interp(np.clip(e, 0.0, self.e_max), self.levels, self.values[n + 1])
        return self.swim - self.flat_weight * uncovered + nxt

    def gait(self, n: int, task: TagTask) -> int:
        """The gait of step ``n`` from the store's state."""
        return int(np.argmax(self._q(n, np.array(task.energy_j))))


class TagLoadAware:
    """The best causal policy that knows the sensor's current load and how many steps it has held,
    but not the future loads: value tables V[n](E, P_s, age) by backward induction over the load
    process of :class:`~piezotail_env.tasks.SegmentedLevel` (a level held for L steps, L uniform in
    ``demand_segment_steps``, then redrawn uniformly from ``sensor_load_range_w``).

    A policy that sees only the state of charge and the harvest can infer the load from one step's
    change of the store (exactly, unless the store is full or flat) and the age from when the
    inferred load last changed, so this bounds what a policy with a memory can reach; the
    clairvoyant :class:`TagOracle` bounds every policy.

    :param load_levels: the load grid (linear interpolation between its levels; the expectation over
        a new level is the trapezoid rule on it).
    """

    def __init__(self, gaits, task: TagTask, s: RewardScales, steps: int = EPISODE_STEPS,
                 energy_levels: int = 401, load_levels: int = 11) -> None:  # fmt: skip
        self.gaits, self.e_max, self.flat_weight = gaits, task.store_capacity_j, task.flat_weight
        self.energy = np.linspace(0.0, self.e_max, energy_levels)
        self.loads = np.linspace(*task.sensor_load_range_w, load_levels)
        w = np.ones(load_levels)
        w[[0, -1]] = 0.5
        self.new_weights = w / w.sum()
        lo, hi = task.demand_segment_steps
        self.max_age = hi
        ages = np.arange(hi + 1)
        #: hazard[a]: probability that a level in its a-th step is redrawn for the next step
        self.hazard = np.where(ages >= lo, 1.0 / np.maximum(hi - ages + 1, 1), 0.0)
        self.dur = 1.0 / gaits["frequency_hz"]
        self.swim = (task.thrust_weight * gaits["thrust_n"] / s.thrust_n
                     - task.effort_weight * gaits["input_power_w"] / s.power_w)  # fmt: skip
        # values[n][:, l, a]: the value of step n's state (E, load level l, age a), a in 1..max_age
        self.values = np.zeros((steps + 1, energy_levels, load_levels, hi + 1))
        for n in range(steps - 1, -1, -1):
            for li, load in enumerate(self.loads):
                for a in range(1, hi + 1):
                    self.values[n, :, li, a] = np.max(self._q(n, self.energy[:, None], load, a), axis=1)

    def _interp(self, energy: np.ndarray, table: np.ndarray) -> np.ndarray:
        return np.interp(np.clip(energy, 0.0, self.e_max), self.energy, table)

    def _q(self, n: int, energy: np.ndarray, load: float, age: int) -> np.ndarray:
        need = load * self.dur
        e = energy + self.gaits["harvested_power_w"] * self.dur - need
        uncovered = np.maximum(0.0, -e) / need
        nxt = self.values[n + 1]
        h = self.hazard[age]
        new = self._interp(e, nxt[:, :, 1] @ self.new_weights) if h > 0.0 else 0.0
        same = 0.0
        if h < 1.0:
            i = int(np.clip(np.searchsorted(self.loads, load) - 1, 0, self.loads.size - 2))
            t = (load - self.loads[i]) / (self.loads[i + 1] - self.loads[i])
            same = self._interp(e, (1.0 - t) * nxt[:, i, age + 1] + t * nxt[:, i + 1, age + 1])
        return self.swim - self.flat_weight * uncovered + h * new + (1.0 - h) * same

    def gait(self, n: int, task: TagTask, age: int) -> int:
        """The gait of step ``n`` from the store, the current load and its age (steps held)."""
        return int(np.argmax(self._q(n, np.array(task.energy_j), task.load_w, age)))


def tag_rule_gait(gaits, n: int, task: TagTask) -> int:
    """:class:`agents.rules.TagRule` on the gait set."""
    return nearest_gait(gaits, *tag_gait(task.state_of_charge()))


#: the gaits a state-of-charge table chooses from: the efficient swims and the 13 Hz harvests
TABLE_GAITS = ((4.0, 7.0), (4.0, 9.0), (4.0, 13.0), (5.0, 13.0), (6.0, 13.0), (7.0, 13.0), (8.0, 13.0),
               (9.0, 13.0), (10.0, 13.0), (11.0, 13.0), (12.0, 13.0))  # fmt: skip


def table_policy(table: list[int]):
    """The chooser of a state-of-charge table: bin b = floor(SoC * bins) takes gait ``table[b]``."""
    bins = len(table)
    return lambda n, t: table[min(bins - 1, int(t.state_of_charge() * bins))]


def best_soc_table(episodes, gaits, s: RewardScales, bins: int = 10, sweeps: int = 3) -> list[int]:
    """The best policy of the state of charge alone that coordinate ascent finds: a gait (of
    :data:`TABLE_GAITS`) per state-of-charge bin, chosen bin by bin to maximise the mean return of
    ``episodes`` ((initial energy, load schedule) pairs), until no bin can change for the better
    or after ``sweeps`` sweeps. It is fitted on those episodes, so its return there is an
    optimistic estimate for a policy without memory (up to the local optimum)."""
    candidates = [nearest_gait(gaits, a, f) for a, f in TABLE_GAITS]

    def score(table: list[int]) -> float:
        choose = table_policy(table)
        return float(np.mean([replay_tag(e0, loads, gaits, s, choose) for e0, loads in episodes]))

    table = [nearest_gait(gaits, 6.0, 13.0)] * bins
    best = score(table)
    for _ in range(sweeps):
        improved = False
        for b in range(bins):
            for c in candidates:
                trial = [*table[:b], c, *table[b + 1 :]]
                value = score(trial)
                if value > best + 1e-12:
                    best, table, improved = value, trial, True
        if not improved:  # no single bin can change for the better: a local optimum
            break
    return table


def replay_tag(e0: float, loads: np.ndarray, gaits, s: RewardScales, choose) -> float:
    """The return of one tag episode (initial energy, load schedule) under ``choose(n, task)``."""
    t = TagTask()
    t.energy_j = e0
    total = 0.0
    for n, load in enumerate(loads):
        t._load.value = float(load)  # noqa: SLF001 - the episode's recorded schedule
        total += _tag_step(t, gaits, choose(n, t), s)
    return total


def tag_episodes(gaits, episodes: int, s: RewardScales, energy_levels: int = 401,
                 load_levels: int = 11, table_sweeps: int = 3) -> dict[str, np.ndarray]:  # fmt: skip
    """Returns per episode of the oracle plan, the load-aware policy, the best state-of-charge table
    (fitted on the same episodes), the tag rule and the best constant gait (``energy_levels`` and
    ``load_levels``: the load-aware policy's grids; ``table_sweeps``: the table's coordinate ascent)."""
    out: dict[str, list[float]] = {"optimal": [], "load aware": [], "rule": []}
    aware = TagLoadAware(gaits, TagTask(), s, energy_levels=energy_levels, load_levels=load_levels)
    constants = np.zeros((episodes, gaits["thrust_n"].size))
    recorded = []
    for seed in range(episodes):
        rng, task = np.random.default_rng(seed), TagTask()
        task.reset(rng)
        e0, loads = task.energy_j, []
        for _ in range(EPISODE_STEPS):
            loads.append(task.load_w)
            task.after_step(rng)
        loads_a = np.array(loads)
        recorded.append((e0, loads_a))
        oracle = TagOracle(loads_a, gaits, task, s)
        out["optimal"].append(replay_tag(e0, loads_a, gaits, s, oracle.gait))
        ages = np.ones(EPISODE_STEPS, dtype=int)
        for n in range(1, EPISODE_STEPS):
            ages[n] = ages[n - 1] + 1 if loads_a[n] == loads_a[n - 1] else 1
        aware_choice = lambda n, t, a=ages: aware.gait(n, t, a[n])  # noqa: E731
        out["load aware"].append(replay_tag(e0, loads_a, gaits, s, aware_choice))
        out["rule"].append(replay_tag(e0, loads_a, gaits, s, lambda n, t: tag_rule_gait(gaits, n, t)))
        for g in range(gaits["thrust_n"].size):
            constants[seed, g] = replay_tag(e0, loads_a, gaits, s, lambda n, t, g=g: g)
    table = best_soc_table(recorded, gaits, s, sweeps=table_sweeps)
    out["soc table"] = [replay_tag(e0, loads, gaits, s, table_policy(table)) for e0, loads in recorded]
    names = (f"{gaits['pitch_amplitude_deg'][g]:g} deg {gaits['frequency_hz'][g]:g} Hz" for g in table)
    print(f"tag: the best state-of-charge table (SoC bins of 0.1, lowest first): {', '.join(names)}")
    best_c = int(np.argmax(constants.mean(axis=0)))
    return {**{k: np.array(v) for k, v in out.items()}, "best constant": constants[:, best_c]}


def tag_load_aware_on_env(gaits, seeds, s: RewardScales, progress: bool = True) -> list[dict[str, float]]:
    """Per seeded env episode (``tag``, the accurate fidelity), the returns of the rule and of the
    surrogate's load-aware policy, which reads the hidden load and its age from the env's task."""
    from tqdm.auto import tqdm

    from agents.envs import make_env
    from agents.rules import rule_for

    aware = TagLoadAware(gaits, TagTask(), s)
    env = make_env("PiezoTail-v0", "tag", {}, None)
    inner, rule = env.unwrapped, rule_for(env)
    rows = []
    try:
        for seed in tqdm(list(seeds), desc="tag on the env", disable=not progress):
            row = {"seed": int(seed)}
            for who in ("rule", "load_aware"):
                obs, _ = env.reset(seed=int(seed))
                rule.reset(int(seed))
                total, n, age, last, done = 0.0, 0, 0, None, False
                while not done:
                    if who == "rule":
                        action = rule.predict(obs)
                    else:
                        load = inner.task.load_w
                        age = age + 1 if load == last else 1
                        last = load
                        g = aware.gait(n, inner.task, min(age, aware.max_age))
                        f = float(gaits["frequency_hz"][g])
                        r_opt = inner.base_config.optimal_resistance_ohm(f)
                        action = inner.command_to_action(float(gaits["pitch_amplitude_deg"][g]), f, r_opt)
                    obs, reward, terminated, truncated, _ = env.step(action)
                    total, n, done = total + float(reward), n + 1, terminated or truncated
                row[f"{who}_return"] = total
            rows.append(row)
    finally:
        env.close()
    return rows


def _on_env(args, gaits, s: RewardScales) -> None:
    rows = tag_load_aware_on_env(gaits, range(args.seed, args.seed + args.episodes), s)
    gap = np.array([r["load_aware_return"] - r["rule_return"] for r in rows])
    half = (
        float(stats.t.ppf(0.975, gap.size - 1) * gap.std(ddof=1) / np.sqrt(gap.size)) if gap.size > 1 else 0.0
    )
    print(f"tag on the env, {gap.size} episodes from seed {args.seed}: rule "
          f"{np.mean([r['rule_return'] for r in rows]):.3f}, load-aware "
          f"{np.mean([r['load_aware_return'] for r in rows]):.3f}; load-aware - rule {gap.mean():+.3f} "
          f"+- {half:.3f} (95 %), {int(np.sum(gap > 0))}/{gap.size} episodes above")  # fmt: skip
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        print(f"wrote {args.out}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--landscape",
        type=Path,
        default=Path("docs/data/tag_landscape.csv"),
        help="the steady landscape CSV of benchmarks/tag_landscape.py (default: %(default)s)",
    )
    ap.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="seeded episodes (default: 200 on the surrogate, 10 on the env)",
    )
    ap.add_argument(
        "--on-env", action="store_true", help="tag's load-aware policy and rule on the env itself"
    )
    ap.add_argument(
        "--seed", type=int, default=1000, help="--on-env: the first episode's seed (default 1000)"
    )
    ap.add_argument("--out", type=Path, default=None, help="CSV of the per-episode returns (optional)")
    args = ap.parse_args()
    gaits, s = load_gaits(args.landscape), scales()
    if args.on_env:
        args.episodes = 10 if args.episodes is None else args.episodes
        _on_env(args, gaits, s)
        return
    args.episodes = 200 if args.episodes is None else args.episodes
    results = {"tradeoff": tradeoff_episodes(gaits, args.episodes, s),
               "tag": tag_episodes(gaits, args.episodes, s)}  # fmt: skip
    rows = []
    for task, res in results.items():
        gap = res["optimal"] - res["rule"]
        below = int(np.sum(gap < 0))  # the tag oracle's energy grid can cost a little on an episode
        means = ", ".join(f"{k} {v.mean():.3f}" for k, v in res.items())
        print(f"{task} (mean of {args.episodes} episodes): {means}; optimal - rule "
              f"{gap.mean():+.3f} ({100 * gap.mean() / abs(res['rule'].mean()):.1f} % of the rule), "
              f"rule - constant {(res['rule'] - res['best constant']).mean():+.3f}; episodes with the "
              f"optimum below the rule: {below}")  # fmt: skip
        for i in range(args.episodes):
            returns = {f"{k.replace(' ', '_')}_return": float(v[i]) for k, v in res.items()}
            rows.append({"task": task, "seed": i, **returns})
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("w", newline="") as fh:
            fields = list(dict.fromkeys(k for row in rows for k in row))  # every task's columns, in order
            w = csv.DictWriter(fh, fieldnames=fields, restval="")
            w.writeheader()
            w.writerows(rows)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
