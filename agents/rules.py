"""Hand-written feedback rules, one per task: the baseline a learned policy is compared with beside the
best constant command (same :class:`~agents.rollout.Policy` protocol as the trained agents).

Each rule reads only what the agent observes and states its physics in its docstring; the numbers
it uses come from the accurate fidelity's steady landscape (docs/tasks.md,
``benchmarks/tag_landscape.py``), not from tuning on the evaluation episodes (the tracking rule's lead,
the one setting chosen on episodes, comes from a sweep on others).

* :class:`PriceRule` (``tradeoff``): a gait chosen by the observed harvest price.
* :class:`TrackingRule` (``thrust_tracking``): the steady map's amplitude for the observed demand, led
  through the env's transition to it.
* :class:`TagRule` (``tag``): a gait chosen by the state of charge.
* :class:`CruiseRule` (``cruise``): feedforward of the drag at the target speed plus proportional
  feedback on the speed error.
* :func:`rule_for`: the rule of a task by name, its defaults or recorded settings;
  :func:`rule_settings`: a task's default rule as settings.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from piezotail_env.tasks import OBSERVED_SPEED_SCALE_M_S

__all__ = ["RULES", "THRUST_13HZ_1DEG_N", "THRUST_13HZ_N", "CruiseRule", "PriceRule", "TagRule",
           "TrackingRule", "amplitude_for_thrust", "rule_for", "rule_settings", "tag_gait"]  # fmt: skip

#: Observation indices the rules read (the env docstring's table).
_OBS_THRUST = 5
_OBS_TASK = 12
_OBS_SPEED = 13


class PriceRule:
    """A gait by the observed harvest price lambda (``tradeoff``).

    The best steady gait of T/T_ref + lambda P_h/P_h_ref - 0.2 P_in/P_ref on the accurate fidelity's
    landscape (docs/tasks.md) is 10 deg, 4 Hz up to lambda = 0.015 (the efficient swim, 1.1 mW);
    above it 13 Hz, where the harvest grows with the amplitude (15 mW at 6 deg to 51 mW at 12 deg),
    with the best amplitude stepping 6 -> 8 -> 10 -> 12 deg at lambda = 0.07, 0.16, 0.24. The rule
    follows the line through the middles of those steps, theta_0 = 6 deg + 25 deg (lambda - 0.04),
    within [6, 12] deg, at R = R_opt(f). Observation 12 (lambda).

    :param env: the PiezoTail-v0 env (wrapped or not) whose action map the rule uses.
    """

    #: the price below which the efficient swim beats harvesting at 13 Hz
    SWIM_BELOW = 0.015

    def __init__(self, env) -> None:
        self.env = env.unwrapped

    def settings(self) -> dict[str, Any]:
        """The rule and its parameters (JSON), as :func:`rule_for` takes them back."""
        return {"rule": type(self).__name__}

    def reset(self, seed: int) -> None:
        """Nothing to reset (the rule has no state of its own)."""

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """The action for the next step (float32)."""
        price = float(obs[_OBS_TASK])
        if price < self.SWIM_BELOW:
            amp, f = 10.0, 4.0
        else:
            amp, f = min(12.0, max(6.0, 6.0 + 25.0 * (price - 0.04))), 13.0
        return self.env.command_to_action(amp, f, self.env.base_config.optimal_resistance_ohm(f))


#: (theta_0 in deg, steady thrust in N) at 13 Hz, U = 0.33 m/s, R_opt, 2 deg apart: the accurate
#: fidelity's landscape (benchmarks/cruise_landscape.py), the feedforward map of the cruise rule
THRUST_13HZ_N = ((2.0, 0.030), (4.0, 0.113), (6.0, 0.235), (8.0, 0.385), (10.0, 0.556), (12.0, 0.746))
#: the same map 1 deg apart, the tracking rule's: the env's steady gaits at 13 Hz and R_opt on the
#: accurate fidelity, the last 2 of 8 cycles (benchmarks/gait_modulation.py,
#: docs/data/gait_modulation.csv). The thrust is convex in the amplitude, so reading a coarser table
#: backwards by linear interpolation asks for too little amplitude between its points (up to 0.2 deg
#: with the 2 deg table, a thrust error of up to 3 %).
THRUST_13HZ_1DEG_N = ((2.0, 0.0298), (3.0, 0.0656), (4.0, 0.1130), (5.0, 0.1701), (6.0, 0.2353),
                      (7.0, 0.3072), (8.0, 0.3850), (9.0, 0.4681), (10.0, 0.5561), (11.0, 0.6484),
                      (12.0, 0.7452))  # fmt: skip


def amplitude_for_thrust(thrust_n: float, table=THRUST_13HZ_N) -> float:
    """The amplitude (deg) whose steady thrust at 13 Hz, R_opt and 0.33 m/s is ``thrust_n``
    (``table``, :data:`THRUST_13HZ_N` by default, interpolated linearly; held at the table's ends)."""
    amp, thrust = (np.array(c) for c in zip(*table, strict=True))
    return float(np.interp(thrust_n, thrust, amp))


class TrackingRule:
    """The steady map's amplitude for the observed demand, led through the transition to it, plus
    optional integral control of the thrust (``thrust_tracking``).

    At ``frequency_hz`` (13 Hz: the harvest grows with the frequency, and the thrust there rises
    monotonically with the amplitude, 0.03 N at 2 deg to 0.75 N at 12 deg) and R = R_opt(f), the
    target amplitude is the one whose steady thrust is the demand (:func:`amplitude_for_thrust` on
    ``table``, the feedforward) plus ``gain_deg`` degrees times the running sum of the
    thrust-coefficient error C_T,demand - C_T,observed (held so that the amplitude stays within the
    env's range). The env moves the amplitude to a new command over the first half of the step's
    cycle (``transition_cycles``), so a step after a change of the command swims partly at the old
    amplitude; the rule commands ``lead`` times the change beyond the target,
    theta_cmd = theta_target + lead (theta_target - theta_previous), theta_previous the last command
    (observation 0). Observations 0, 5 (the last step's thrust / T_ref) and 12 (the demand / T_ref).

    Defaults: the 1 deg table, ``lead`` 0.65 and no integral. ``lead`` from a sweep on episodes
    2000-2009 (not the evaluation's): 0, 0.2, 0.35, 0.5, 0.65, 0.8, 1.0 score 50.79, 51.76, 52.33,
    52.64, 52.75, 52.52 and 48.15 (1.0 rings), the 2 deg table without lead 49.49. On the ten
    evaluation episodes (seeds 1000-1009) the rule scores 51.95 (docs/tasks.md); the 2 deg map alone,
    ``TrackingRule(env, lead=0, table=THRUST_13HZ_N)``, 48.92, and integral control alone (no
    feedforward, gain 8 from the middle of the range) 42.54: these were the task's earlier rules.

    :param env: the PiezoTail-v0 env (wrapped or not) whose action map the rule uses.
    :param gain_deg: integral gain (deg per unit of thrust-coefficient error), >= 0.
    :param feedforward: False for integral control alone, from the middle of the amplitude range.
    :param lead: the fraction of each change of the target commanded beyond it, in [0, 2].
    :param table: the (deg, N) thrust map at ``frequency_hz`` the feedforward reads backwards.
    """

    def __init__(self, env, gain_deg: float = 0.0, frequency_hz: float = 13.0, feedforward: bool = True,
                 lead: float = 0.65, table=THRUST_13HZ_1DEG_N) -> None:  # fmt: skip
        if not 0.0 <= float(gain_deg) <= 1e3:
            raise ValueError(
                f"gain_deg must be in [0, 1000] (deg per unit thrust coefficient), got {gain_deg!r}"
            )
        if not 0.0 <= float(lead) <= 2.0:
            raise ValueError(f"lead must be in [0, 2] (a fraction of the change of the target), got {lead!r}")
        self.env = env.unwrapped
        self.gain_deg = float(gain_deg)
        self.frequency_hz = float(frequency_hz)
        self.feedforward = bool(feedforward)
        self.lead = float(lead)
        self.table = tuple((float(a), float(t)) for a, t in table)
        self.integral_deg = 0.0
        self.reset(0)

    def settings(self) -> dict[str, Any]:
        """The rule and its parameters (JSON), as :func:`rule_for` takes them back."""
        return {"rule": type(self).__name__, "gain_deg": self.gain_deg, "frequency_hz": self.frequency_hz,
                "feedforward": self.feedforward, "lead": self.lead,
                "table": [list(row) for row in self.table]}  # fmt: skip

    def reset(self, seed: int) -> None:
        """Clear the integral (the rule is deterministic); without feedforward it starts at the
        middle of the amplitude range."""
        self.integral_deg = 0.0 if self.feedforward else 0.5 * sum(self.env.amplitude_range_deg)

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """The action for the next step (float32)."""
        lo, hi = self.env.amplitude_range_deg
        demand = float(obs[_OBS_TASK])
        ff = (
            amplitude_for_thrust(demand * self.env.thrust_reference_n, self.table)
            if self.feedforward
            else 0.0
        )
        error = demand - float(obs[_OBS_THRUST])
        self.integral_deg = min(hi - ff, max(lo - ff, self.integral_deg + self.gain_deg * error))
        target = min(hi, max(lo, ff + self.integral_deg))
        previous = self.env.action_to_command(np.asarray(obs[:3]))[0]
        amp = min(hi, max(lo, target + self.lead * (target - previous)))
        r_opt = self.env.base_config.optimal_resistance_ohm(self.frequency_hz)
        return self.env.command_to_action(amp, self.frequency_hz, r_opt)


def tag_gait(soc: float, soc_full: float = 0.9, soc_low: float = 0.3) -> tuple[float, float]:
    """The gait of :class:`TagRule` at a state of charge ``soc``: (theta_0 in deg, f in Hz)."""
    if soc >= soc_full:
        return 4.0, 7.0
    return 6.0 + 4.0 * max(0.0, soc_low - soc) / soc_low, 13.0


class TagRule:
    """A gait by the state of charge (``tag``).

    At a state of charge of ``soc_full`` or more, the efficient gait, 4 deg at 7 Hz (swim reward
    T/T_ref - 0.2 P_in/P_ref = +0.139, within 0.006 of the landscape's best, harvesting 4.4 mW: a
    nearly full store has little room to bank more). Below it, 13 Hz, where the harvest grows with
    the amplitude: 6 deg (14.6 mW, the knee of the landscape's harvest cost: swim reward +0.124,
    within 0.015 of the best) while the store holds ``soc_low`` or more, the amplitude then rising
    linearly to 10 deg (36.8 mW, swim reward -0.14) at an empty store, since the flat penalty (2 per
    uncovered load) outweighs the swim reward lost. R = R_opt(f) throughout. Observation 12
    (2 SoC - 1). The loads the rule cannot see range over 2-40 mW, so it reacts to a load only
    once the store shows it (docs/tasks.md).

    :param env: the PiezoTail-v0 env (wrapped or not) whose action map the rule uses.
    :param soc_full: the state of charge from which the rule swims efficiently, in (0, 1].
    :param soc_low: the state of charge below which the amplitude rises, in (0, ``soc_full``].
    """

    def __init__(self, env, soc_full: float = 0.9, soc_low: float = 0.3) -> None:
        self.env = env.unwrapped
        if not 0.0 < soc_full <= 1.0:
            raise ValueError(f"soc_full must be in (0, 1], got {soc_full!r}")
        if not 0.0 < soc_low <= soc_full:
            raise ValueError(f"soc_low must be in (0, soc_full = {soc_full}], got {soc_low!r}")
        self.soc_full, self.soc_low = float(soc_full), float(soc_low)

    def settings(self) -> dict[str, Any]:
        """The rule and its parameters (JSON), as :func:`rule_for` takes them back."""
        return {"rule": type(self).__name__, "soc_full": self.soc_full, "soc_low": self.soc_low}

    def reset(self, seed: int) -> None:
        """Nothing to reset (the rule has no state of its own)."""

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """The action for the next step (float32)."""
        amp, f = tag_gait(0.5 * (float(obs[_OBS_TASK]) + 1.0), self.soc_full, self.soc_low)
        return self.env.command_to_action(amp, f, self.env.base_config.optimal_resistance_ohm(f))


class CruiseRule:
    """Feedforward of the body's drag at the target speed plus proportional feedback on the speed
    error (``cruise``).

    At 13 Hz and R = R_opt(f), the amplitude whose steady thrust at U_ref equals the drag at the
    target speed, D_ref (U_target / U_ref)^2 (interpolated in :data:`THRUST_13HZ_N`, the accurate
    fidelity's steady thrust at 13 Hz and 0.33 m/s, docs/tasks.md), plus ``gain_deg`` degrees per
    unit of (U_target - U) / U_ref, within the env's range. Observations 12 (the target) and 13 (the
    body's speed). The thrust at 13 Hz rises by ~0.075 N per degree near 8 deg, so the default 30
    deg adds ~2.3 N per m/s of speed error to the drag's own 1.8 N per m/s at U_ref: the body's
    speed time constant falls from 1 s to about 0.2 s. It holds every target at 13 Hz, where the
    cheapest steady gait lies below 13 Hz for the low targets (docs/tasks.md).

    :param env: the PiezoTail-v0 env (wrapped or not) whose action map and task the rule uses.
    """

    def __init__(self, env, gain_deg: float = 30.0, frequency_hz: float = 13.0) -> None:
        self.env = env.unwrapped
        self.gain_deg = float(gain_deg)
        self.frequency_hz = float(frequency_hz)

    def settings(self) -> dict[str, Any]:
        """The rule and its parameters (JSON), as :func:`rule_for` takes them back."""
        return {"rule": type(self).__name__, "gain_deg": self.gain_deg, "frequency_hz": self.frequency_hz}

    def reset(self, seed: int) -> None:
        """Nothing to reset (the rule has no state of its own)."""

    def feedforward_deg(self, target_m_s: float) -> float:
        """The amplitude whose steady thrust at 13 Hz is the drag at ``target_m_s`` (deg)."""
        env = self.env
        u_ref = env.episode_config.freestream_speed_m_s
        return amplitude_for_thrust(env.task.body_drag_n * (target_m_s / u_ref) ** 2)

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """The action for the next step (float32)."""
        lo, hi = self.env.amplitude_range_deg
        target = OBSERVED_SPEED_SCALE_M_S * (float(obs[_OBS_TASK]) + 1.0)
        error = float(obs[_OBS_TASK]) - float(obs[_OBS_SPEED])  # (U_target - U) / the scale
        amp = min(hi, max(lo, self.feedforward_deg(target) + self.gain_deg * error))
        r_opt = self.env.base_config.optimal_resistance_ohm(self.frequency_hz)
        return self.env.command_to_action(amp, self.frequency_hz, r_opt)


#: The rule of each task.
RULES = {"tradeoff": PriceRule, "thrust_tracking": TrackingRule, "tag": TagRule, "cruise": CruiseRule}


def rule_settings(task: str) -> dict[str, Any]:
    """The settings of ``task``'s default rule (its :meth:`settings`, from the constructor's
    defaults: no env needed).

    :raises ValueError: for a task without a rule.
    """
    import inspect
    import json

    if task not in RULES:
        raise ValueError(f"the task {task!r} has no hand-written rule (the rules: {sorted(RULES)})")
    cls = RULES[task]
    params = list(inspect.signature(cls.__init__).parameters.values())[2:]  # after self, env
    # as JSON keeps them (tuples become lists), the form settings() returns and run_config.json holds
    return json.loads(json.dumps({"rule": cls.__name__, **{p.name: p.default for p in params}}))


def rule_for(env, settings: dict[str, Any] | None = None):
    """The hand-written rule of ``env``'s task: its default, or the one ``settings`` describe (a
    rule's :meth:`settings`, as a residual run's ``run_config.json`` records the rule it was trained
    on, so that a later change of a rule's defaults does not change the policy).

    :raises ValueError: for a task without a rule (naming the tasks that have one), or settings of
        another task's rule or with a parameter the rule does not take or rejects.
    """
    task = env.unwrapped.task.name
    if task not in RULES:
        raise ValueError(f"the task {task!r} has no hand-written rule (the rules: {sorted(RULES)}); "
                         "its best policy is a constant command (agents.baselines.grid_search)")  # fmt: skip
    cls = RULES[task]
    if settings is None:
        return cls(env)
    params = dict(settings)
    name = params.pop("rule", None)
    if name != cls.__name__:
        raise ValueError(f"rule settings {settings!r} are not of {task!r}'s rule {cls.__name__}")
    try:
        return cls(env, **params)
    except TypeError as exc:
        raise ValueError(f"rule settings {settings!r} do not fit {cls.__name__}: {exc}") from None
