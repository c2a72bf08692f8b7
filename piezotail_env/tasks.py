"""Tasks of ``PiezoTail-v0``: reward with its terms, demand schedule, the task's observation, info.

A task is an object the environment holds (``env.task``); the environment knows no task by name.
Tasks are registered by name in :data:`TASKS`; :func:`make_task` builds one. Adding a task is one
:class:`Task` subclass here plus one :func:`register_task` call (docs/architecture.md).

No physics here: a task sees the cycle statistics of each env step
(:func:`piezotail_env.diagnostics.window_statistics`) and the env's reference scales.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from piezotail_env.validation import check_nonnegative, check_range, check_real, is_integer

__all__ = [
    "BENCHMARK_TASKS",
    "DEFAULT_TASK",
    "OBSERVED_SPEED_SCALE_M_S",
    "TASK_ROLES",
    "TASKS",
    "CruiseTask",
    "RewardScales",
    "SegmentedLevel",
    "TagTask",
    "Task",
    "TimedLevel",
    "ThrustTrackingTask",
    "TradeoffTask",
    "body_speed_after",
    "make_task",
    "mean_speed_error",
    "register_task",
    "task_class",
]


#: The speed scale of the env's speed observations (m/s, the paper's U_inf): a speed U is observed as
#: U / scale - 1 (observation 13, and the cruise's target as observation 12)
OBSERVED_SPEED_SCALE_M_S = 0.33


@dataclass(frozen=True)
class RewardScales:
    """The env's reference scales: T_ref = 1/2 rho U^2 b c (N), P_ref = T_ref U (W), and
    ``harvest_w`` = P_h_ref (W)."""

    thrust_n: float
    power_w: float
    harvest_w: float


class Task:
    """Base of every task: the reward weights and the (empty) demand schedule.

    :param thrust_weight: weight of T / T_ref. :param harvest_weight: weight of P_h / P_h_ref.
    :param effort_weight: weight of -P_in / P_ref. :param tracking_weight: weight of
        -|T - T_d| / T_ref. :param thrust_demand_range: (low, high) demand levels (thrust
        coefficients). :param demand_segment_steps: (low, high) steps per demand (or load) level.
    :param store_capacity_j: the tag's energy store (J). :param sensor_load_range_w: (low, high)
        levels of the tag's sensor load (W). :param flat_weight: weight of the load's uncovered
        fraction. :param harvest_price_range: (low, high) levels of the harvest's price in
        ``tradeoff`` (a factor on ``harvest_weight``). :param target_speed_range: (low, high) levels
        of ``cruise``'s target speed (m/s). :param speed_weight: weight of -|U - U_target| / U_ref.
    :param body_drag_n: the body's drag at U_ref (N). :param body_time_constant_s: the body's speed
        time constant at U_ref, m U_ref / (2 D_ref) (s). :param target_hold_s: (low, high) seconds
        each of ``cruise``'s target speeds is held. :param episode_duration_s: swimming time after
        which ``cruise`` ends its episode (s).
    Every task accepts every keyword (they are env keywords); each uses the ones it names.
    """

    name: ClassVar[str] = ""
    #: one line for ``--help`` texts and docs
    description: ClassVar[str] = ""
    #: what the task is for, one of :data:`TASK_ROLES`: "benchmark", a hand-written rule leaves room
    #: that learned policies take (they beat the rule and the best constant by a clear margin,
    #: docs/results.md); "check", learned policies reach the task's rule and do not beat it by a clear
    #: margin, the rule being near-optimal where its surrogate's optimum is known
    #: (``benchmarks/task_headroom.py``, ``benchmarks/cruise_landscape.py``; modulating the gait cycle
    #: by cycle stays on the steady envelope, ``benchmarks/gait_modulation.py``): a learner should reach
    #: the rule and beat every constant command (docs/tasks.md). No registered task is a benchmark.
    role: ClassVar[str] = ""

    def __init__(
        self,
        *,
        thrust_weight: float = 1.0,
        harvest_weight: float = 1.0,
        effort_weight: float = 0.2,
        tracking_weight: float = 4.0,
        thrust_demand_range: tuple[float, float] = (0.1, 0.8),
        demand_segment_steps: tuple[int, int] = (6, 16),
        store_capacity_j: float = 0.04,
        sensor_load_range_w: tuple[float, float] = (0.002, 0.04),
        flat_weight: float = 2.0,
        harvest_price_range: tuple[float, float] = (0.0, 0.3),
        target_speed_range: tuple[float, float] = (0.22, 0.42),
        speed_weight: float = 4.0,
        body_drag_n: float = 0.3,
        body_time_constant_s: float = 1.0,
        target_hold_s: tuple[float, float] = (0.5, 1.2),
        episode_duration_s: float = 4.8,
    ) -> None:
        self.target_hold_s = check_range("target_hold_s", target_hold_s, 0.01, 1e4, allow_equal=True)
        self.episode_duration_s = check_real("episode_duration_s", episode_duration_s, 0.01, 1e5)
        self.target_speed_range = check_range("target_speed_range", target_speed_range, 0.05, 2.0)
        self.speed_weight = check_nonnegative("speed_weight", speed_weight)
        self.body_drag_n = check_real("body_drag_n", body_drag_n, 1e-4, 100.0)
        self.body_time_constant_s = check_real("body_time_constant_s", body_time_constant_s, 0.01, 1e3)
        self.harvest_price_range = check_range("harvest_price_range", harvest_price_range, 0.0, 100.0,
                                               allow_equal=True)  # fmt: skip
        self.store_capacity_j = check_real("store_capacity_j", store_capacity_j, 1e-6, 1e3)
        self.sensor_load_range_w = check_range("sensor_load_range_w", sensor_load_range_w, 0.0, 10.0)
        if self.sensor_load_range_w[0] <= 0.0:
            raise ValueError(
                f"sensor_load_range_w must be a pair 0 < low < high <= 10 (W), got {sensor_load_range_w!r}"
            )
        self.flat_weight = check_nonnegative("flat_weight", flat_weight)
        self.thrust_weight = check_nonnegative("thrust_weight", thrust_weight)
        self.harvest_weight = check_nonnegative("harvest_weight", harvest_weight)
        self.effort_weight = check_nonnegative("effort_weight", effort_weight)
        self.tracking_weight = check_nonnegative("tracking_weight", tracking_weight)
        self.thrust_demand_range = check_range("thrust_demand_range", thrust_demand_range, -5.0, 5.0)
        seg = demand_segment_steps
        if (not isinstance(seg, (tuple, list)) or len(seg) != 2 or not all(is_integer(x) for x in seg)
                or not 1 <= seg[0] <= seg[1] <= 10_000):  # fmt: skip
            raise ValueError(
                f"demand_segment_steps must be a pair of integers 1 <= low <= high <= 10000, got {seg!r}"
            )
        self.demand_segment_steps = (int(seg[0]), int(seg[1]))

    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode (after the env drew its initial command from ``rng``)."""

    def demand_coefficient(self) -> float:
        """The current thrust demand as a thrust coefficient; 0 = none."""
        return 0.0

    def observation(self) -> float:
        """The task's own observation (observation 12 of the env), of order one: the thrust demand
        coefficient by default."""
        return self.demand_coefficient()

    def info(self) -> dict[str, float]:
        """The task's state for the env's ``info`` (SI units in the key names)."""
        return {}

    def flow_speed_bounds(self) -> tuple[float, float] | None:
        """(low, high) of the swimming speeds the task may set (m/s); None (default): the
        episode's speed throughout, the solver's flow speed never changes."""
        return None

    def flow_speed_m_s(self) -> float | None:
        """The swimming speed of the next step (m/s); None (default): the episode's."""
        return None

    def after_step(self, rng: np.random.Generator) -> None:
        """Advance the task's schedule by one env step."""

    def truncated(self) -> bool:
        """True when the task ends the episode after the step just taken (``cruise``: its swimming
        time is up); False (default): the registration's step limit alone ends it."""
        return False

    def reward(self, stats: dict[str, float], demand_c: float, scales: RewardScales) -> tuple[float, dict]:
        """(reward, its terms) of one step's statistics under the demand of that step. Called once
        per successful step; a task with a state of its own (the tag's energy store) advances it
        here, from the step's statistics."""
        raise NotImplementedError


class _HeldLevel:
    """A level drawn uniformly from ``value_range`` and held for a while (:meth:`_hold`), then drawn
    again; the schedules of the tasks."""

    def __init__(self, value_range: tuple[float, float]) -> None:
        self.value_range = value_range
        self.value = float(value_range[0])
        self._left: float = 0.0

    def reset(self, rng: np.random.Generator) -> None:
        """Draw the first level of an episode."""
        self._left = 0.0
        self._draw(rng)

    def _used(self, rng: np.random.Generator, amount: float) -> None:
        self._left -= amount
        self._draw(rng)

    def _hold(self, rng: np.random.Generator) -> float:
        raise NotImplementedError

    def _draw(self, rng: np.random.Generator) -> None:
        if self._left <= 0:
            self.value = float(rng.uniform(*self.value_range))
            self._left = self._hold(rng)


class SegmentedLevel(_HeldLevel):
    """A level drawn uniformly from ``value_range`` and held for a number of steps drawn uniformly
    from ``segment_steps`` (inclusive), then drawn again: the price of ``tradeoff``, the tag's load.

    :param value_range: (low, high) of the level.
    :param segment_steps: (low, high) steps per level.
    """

    def __init__(self, value_range: tuple[float, float], segment_steps: tuple[int, int]) -> None:
        super().__init__(value_range)
        self.segment_steps = segment_steps

    def advance(self, rng: np.random.Generator) -> None:
        """One step on: a new level when the current one's steps are used up."""
        self._used(rng, 1)

    def _hold(self, rng: np.random.Generator) -> float:
        return int(rng.integers(self.segment_steps[0], self.segment_steps[1] + 1))


class TimedLevel(_HeldLevel):
    """A level held for a time drawn uniformly from ``hold_s`` (s), then drawn again from
    ``value_range``; the time is that of the steps taken, and a new level starts with the step after
    the one in which the last one's time ran out (the target speed of ``cruise``).

    :param value_range: (low, high) of the level.
    :param hold_s: (low, high) seconds per level.
    """

    def __init__(self, value_range: tuple[float, float], hold_s: tuple[float, float]) -> None:
        super().__init__(value_range)
        self.hold_s = hold_s

    def advance(self, rng: np.random.Generator, duration_s: float) -> None:
        """``duration_s`` (s) on: a new level when the current one's time is used up."""
        self._used(rng, duration_s)

    def _hold(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(*self.hold_s))


class TradeoffTask(Task):
    """Trade thrust against harvest at a price that changes along the episode.

    ``thrust_weight T/T_ref + lambda P_h/P_h_ref - effort_weight P_in/P_ref``, where the harvest's
    weight lambda = ``harvest_weight`` p and the price p takes levels drawn uniformly from
    ``harvest_price_range``, each held for a random number of steps in ``demand_segment_steps``
    (a mission planner's value of banked energy). Observation 12 is lambda.

    Default prices 0-0.3: on the accurate fidelity's steady landscape the best gait moves with
    lambda through the action range, from 10 deg, 4 Hz (lambda = 0: swim efficiently) to 6, 8, 10
    and 12 deg at 13 Hz (lambda = 0.05, 0.1, 0.2, 0.3); averaged over the prices the best constant
    (8 deg, 13 Hz) scores 0.056 per step less than the best gait at each price (docs/tasks.md).
    ``harvest_price_range=(1, 1)`` is a stationary task whose optimum is a constant command.
    """

    name = "tradeoff"
    description = "trade thrust against harvested power at a changing, observed price, minus the input power"
    #: a contextual bandit: the observed price sets each step's best gait and no step couples to the
    #: next, so the price rule is optimal to 0.7 % on the surrogate
    role = "check"

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        self._price = SegmentedLevel(self.harvest_price_range, self.demand_segment_steps)

    def reset(self, rng):
        self._price.reset(rng)

    def after_step(self, rng):
        self._price.advance(rng)

    @property
    def price(self) -> float:
        """The current price (-)."""
        return self._price.value

    def harvest_value(self) -> float:
        """lambda = ``harvest_weight`` x the current price (-)."""
        return self.harvest_weight * self.price

    def observation(self):
        return self.harvest_value()

    def info(self):
        return {"harvest_price": self.harvest_value()}

    def reward(self, stats, demand_c, scales):
        terms = {
            "harvest": self.harvest_value() * (stats["harvested_power_w"] / scales.harvest_w),
            "effort": -self.effort_weight * (stats["input_power_w"] / scales.power_w),
            "thrust": self.thrust_weight * (stats["thrust_n"] / scales.thrust_n),
        }
        return float(sum(terms.values())), terms


class ThrustTrackingTask(Task):
    """``-tracking_weight |T - T_d|/T_ref + harvest_weight P_h/P_h_ref - effort_weight P_in/P_ref``;
    the demand T_d moves smoothly (over 3 steps) between random levels drawn uniformly from
    ``thrust_demand_range``, each held for a random number of steps in ``demand_segment_steps``."""

    name = "thrust_tracking"
    description = "track a changing thrust demand while harvesting, at little input power"
    #: the steady map's amplitude for the observed demand, led through the transition, scores 52.0;
    #: residual SAC, TD3 and PPO on it stay below it (-0.07 at best over 9 runs)
    role = "check"

    def reset(self, rng):
        self._level_steps = 0
        self._prev = self._next = 0.0
        self._t = 0
        self._new_segment(rng, first=True)

    def _new_segment(self, rng: np.random.Generator, first: bool = False) -> None:
        lo, hi = self.thrust_demand_range
        self._prev = float(rng.uniform(lo, hi)) if first else self._next
        self._next = float(rng.uniform(lo, hi))
        self._level_steps = int(rng.integers(self.demand_segment_steps[0], self.demand_segment_steps[1] + 1))
        self._t = 0

    def demand_coefficient(self):
        n = self._level_steps
        ramp = min(3, n)
        x = min(self._t / ramp, 1.0) if ramp > 0 else 1.0
        s = x * x * (3.0 - 2.0 * x)
        return self._prev + (self._next - self._prev) * s

    def after_step(self, rng):
        self._t += 1
        if self._t >= self._level_steps:
            self._new_segment(rng)

    def reward(self, stats, demand_c, scales):
        terms = {
            "harvest": self.harvest_weight * (stats["harvested_power_w"] / scales.harvest_w),
            "effort": -self.effort_weight * (stats["input_power_w"] / scales.power_w),
            "tracking": -self.tracking_weight * abs(stats["thrust_n"] / scales.thrust_n - demand_c),
        }
        return float(sum(terms.values())), terms


class TagTask(Task):
    """A self-powered tag: an energy store charged by the harvest keeps a sensor running.

    The store holds E in [0, ``store_capacity_j``] (J): E += (P_h - P_s) dt over each step, P_h
    the step's mean harvested power and dt its duration; a charge above the capacity is lost and
    the load a flat store cannot cover is the step's uncovered fraction u = deficit / (P_s dt).
    The sensor's load P_s (W) takes levels drawn uniformly from ``sensor_load_range_w``, each held
    for a random number of steps in ``demand_segment_steps``; it is not observed (the state of
    charge is, so the task has memory: the store integrates the past harvest and load). Reward
    ``thrust_weight T/T_ref - effort_weight P_in/P_ref - flat_weight u``. Observation 12 is
    2 E / E_max - 1; an episode starts at a state of charge drawn from [0.3, 0.7].

    Defaults: a 40 mJ store (an 80 mF supercapacitor between 1.0 and 1.4 V holds 38 mJ) and a
    2-40 mW load (an acoustic tag from listening to transmitting): the paper's tail harvests 2-15 mW
    at the gaits that swim most efficiently (4-6 deg, 7-13 Hz on the accurate fidelity) and up to
    51 mW at 12 deg, 13 Hz, where T/T_ref - 0.2 P_in/P_ref falls from +0.14 to -0.47, so covering
    the load costs swimming reward and the store decides how much to pay when. The load's range
    spans that whole range of harvests, so the gait a load calls for depends on the load: a policy
    that infers it (from one step's change of the store and the observed harvest) can gain about
    15 % over the best policy of the state of charge alone (docs/tasks.md).
    """

    name = "tag"
    description = "keep a tag's sensor powered from a store the harvest charges, swimming efficiently"
    #: the state of charge integrates the hidden load, so feedback on it acts as integral control: the
    #: rule equals the best policy of the state of charge on the surrogate, and knowing the load is
    #: worth 7 % on the env
    role = "check"
    #: the state of charge an episode starts at is drawn from this range
    INITIAL_CHARGE = (0.3, 0.7)

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        self.energy_j = 0.5 * self.store_capacity_j
        self._load = SegmentedLevel(self.sensor_load_range_w, self.demand_segment_steps)
        self._step_load_w = 0.0  # the load of the last step (info)
        self._uncovered_j = 0.0

    def reset(self, rng):
        self.energy_j = float(rng.uniform(*self.INITIAL_CHARGE)) * self.store_capacity_j
        self._uncovered_j = 0.0
        self._load.reset(rng)
        self._step_load_w = 0.0

    def after_step(self, rng):
        self._load.advance(rng)

    @property
    def load_w(self) -> float:
        """The sensor's current load (W)."""
        return self._load.value

    def state_of_charge(self) -> float:
        """E / E_max (-)."""
        return self.energy_j / self.store_capacity_j

    def observation(self):
        return 2.0 * self.state_of_charge() - 1.0

    def info(self):
        return {"stored_energy_j": self.energy_j, "state_of_charge": self.state_of_charge(),
                "sensor_load_w": self._step_load_w, "uncovered_energy_j": self._uncovered_j}  # fmt: skip

    def store(self, harvested_w: float, duration_s: float) -> float:
        """Advance the store over one step; returns the uncovered fraction of the load's energy."""
        self._step_load_w = self.load_w
        need = self.load_w * duration_s
        e = self.energy_j + harvested_w * duration_s - need
        self._uncovered_j = max(0.0, -e)
        self.energy_j = min(max(e, 0.0), self.store_capacity_j)
        return self._uncovered_j / need if need > 0.0 else 0.0

    def reward(self, stats, demand_c, scales):
        uncovered = self.store(stats["harvested_power_w"], stats["duration_s"])
        terms = {
            "thrust": self.thrust_weight * (stats["thrust_n"] / scales.thrust_n),
            "effort": -self.effort_weight * (stats["input_power_w"] / scales.power_w),
            "flat": -self.flat_weight * uncovered,
        }
        return float(sum(terms.values())), terms


def body_speed_after(speed: float, thrust: float, duration: float, drag_factor: float, mass: float) -> float:
    """The body's speed (m/s) after ``duration`` (s) of m dU/dt = T - k U^2 from U = ``speed``,
    the thrust T (N) constant: the exact solution (tanh/coth towards U_eq = sqrt(T/k) for T > 0,
    1/(1 + k U t/m) for T = 0, a tangent down to rest for T < 0). ``drag_factor`` k (N s^2/m^2),
    ``mass`` m (kg). A non-finite thrust gives NaN."""
    if not math.isfinite(thrust):
        return math.nan
    k_m = drag_factor / mass
    if thrust > 0.0:
        ue = math.sqrt(thrust / drag_factor)
        lam = k_m * ue * duration
        if speed < ue:
            return ue * math.tanh(math.atanh(speed / ue) + lam)
        if speed > ue:
            return ue / math.tanh(math.atanh(ue / speed) + lam)
        return ue
    if thrust == 0.0:
        return speed / (1.0 + k_m * speed * duration)
    a = math.sqrt(-thrust / drag_factor)
    psi = math.atan(speed / a) - k_m * a * duration
    return a * math.tan(psi) if psi > 0.0 else 0.0


def mean_speed_error(speed: float, thrust: float, duration: float, drag_factor: float, mass: float,
                     target: float, bounds: tuple[float, float], intervals: int = 8) -> float:  # fmt: skip
    """(1/t) times the integral over t = ``duration`` (s) of |U(t) - ``target``| (m/s), U(t) the
    body's speed from ``speed`` under the constant ``thrust`` (:func:`body_speed_after`, clipped to
    ``bounds``). U(t) is monotone, so it crosses the target at most once: the crossing is found by
    bisection and each side integrated by Simpson's rule on ``intervals`` intervals (the integrand
    is smooth there). A zero ``duration`` gives |U(0) - target|."""

    def error(t: float) -> float:
        u = body_speed_after(speed, thrust, t, drag_factor, mass) if t > 0.0 else speed
        return min(max(u, bounds[0]), bounds[1]) - target

    def simpson(a: float, b: float) -> float:
        h = (b - a) / intervals
        total = abs(error(a)) + abs(error(b))
        for i in range(1, intervals):
            total += (4.0 if i % 2 else 2.0) * abs(error(a + i * h))
        return total * h / 3.0

    if duration <= 0.0:
        return abs(error(0.0))
    first, last = error(0.0), error(duration)
    if first * last >= 0.0:
        return simpson(0.0, duration) / duration
    lo, hi = 0.0, duration
    for _ in range(60):  # to the double's resolution of the step
        mid = 0.5 * (lo + hi)
        if (error(mid) > 0.0) == (first > 0.0):
            lo = mid
        else:
            hi = mid
    crossing = 0.5 * (lo + hi)
    return (simpson(0.0, crossing) + simpson(crossing, duration)) / duration


class CruiseTask(Task):
    """Hold a target swimming speed that changes along the episode, at the least net power: the
    tail propels a body whose speed follows the cycle-averaged momentum balance. The task is
    defined in seconds, not steps: each step is one flapping cycle, whose length 1/f the policy
    chooses.

    The body (mass m, drag D(U) = D_ref (U / U_ref)^2, U_ref the configuration's U_inf) moves by
    m dU/dt = T - D(U) with each step's mean thrust T held over the step
    (:func:`body_speed_after`, exact for a constant T), and the next step swims at the new speed:
    the solver's free stream changes between steps. The target speed takes levels drawn uniformly
    from ``target_speed_range``, each held for a time drawn uniformly from ``target_hold_s``; it is
    observation 12 (U_target / U_ref - 1), the body's speed observation 13. The task ends the
    episode (truncation) once ``episode_duration_s`` of swimming have passed. Each step's reward is
    the cost over the step, per :attr:`REWARD_INTERVAL_S`:
    ``-(dt / 0.1 s) (speed_weight e / U_ref + effort_weight (P_in - P_h) / P_ref)``, with e the
    mean of |U(t) - U_target| over the step (:func:`mean_speed_error`, exact up to quadrature) and
    dt the step's duration (its part before the episode's end): the input power less the harvest is
    the net power the tail costs. The return is then the time integral of the cost, whatever the
    gaits and the number of steps. m = 2 D_ref tau / U_ref from the time constant tau =
    ``body_time_constant_s`` (the speed's relaxation time at U_ref). The speed is kept within
    :attr:`SPEED_BOUNDS` (m/s), where the solvers' wake is sized; an episode starts at a speed drawn
    from the target range.

    Defaults: D_ref = 0.3 N (about the tail's steady thrust at 7 deg, 13 Hz at U_ref), tau = 1 s (a 1.8
    kg body: a fish of about 45 cm behind a 9 cm tail), targets 0.22-0.42 m/s (drags of 0.13-0.49
    N) held 0.5-1.2 s (6-16 cycles at 13 Hz), episodes of 4.8 s (63 steps at 13 Hz, within the
    registration's 64): every target is held by gaits inside the action range, the cheapest one
    moves with the target (10.8 deg, 3 Hz at 0.22 m/s; 8 deg, 11-13 Hz at 0.38-0.42 m/s), and the
    speed carries a gait's consequences over the next steps (docs/tasks.md).
    """

    name = "cruise"
    description = "hold a changing target speed of a self-propelled body at the least net power"
    #: the rule holds each target at 13 Hz, within 2 % of the return of the steady optimum (the
    #: cheapest gait at each target); SAC, TD3 and PPO policies on the rule tie it
    role = "check"
    #: the body's speed is kept within these bounds (m/s): the solvers' wake buffer is sized for the lower
    SPEED_BOUNDS = (0.15, 0.6)
    #: a step's reward is its cost per this time (s): a step of 1/13 Hz counts 0.77 of it
    REWARD_INTERVAL_S = 0.1

    def __init__(self, **options: Any) -> None:
        super().__init__(**options)
        lo, hi = self.target_speed_range
        if not (self.SPEED_BOUNDS[0] <= lo and hi <= self.SPEED_BOUNDS[1]):
            raise ValueError(
                f"target_speed_range must lie within {self.SPEED_BOUNDS} m/s for cruise, "
                f"got {self.target_speed_range!r}"
            )
        self._target = TimedLevel(self.target_speed_range, self.target_hold_s)
        self.speed_m_s = 0.5 * (lo + hi)
        self._step_target = self.speed_m_s
        self.elapsed_s = 0.0
        self._step_s = 0.0

    def reset(self, rng):
        self._target.reset(rng)
        self.speed_m_s = float(rng.uniform(*self.target_speed_range))
        self._step_target = self._target.value
        self.elapsed_s = 0.0
        self._step_s = 0.0

    def after_step(self, rng):
        self._target.advance(rng, self._step_s)
        self._step_s = 0.0

    def truncated(self):
        return self.elapsed_s >= self.episode_duration_s

    @property
    def target_m_s(self) -> float:
        """The current target speed (m/s)."""
        return self._target.value

    def flow_speed_bounds(self):
        return self.SPEED_BOUNDS

    def flow_speed_m_s(self):
        return self.speed_m_s

    def body_mass_kg(self, reference_speed_m_s: float) -> float:
        """m = 2 D_ref tau / U_ref (kg)."""
        return 2.0 * self.body_drag_n * self.body_time_constant_s / reference_speed_m_s

    def observation(self):
        return self.target_m_s / OBSERVED_SPEED_SCALE_M_S - 1.0

    def info(self):
        return {"speed_m_s": self.speed_m_s, "target_speed_m_s": self._step_target,
                "elapsed_s": self.elapsed_s}  # fmt: skip

    def reward(self, stats, demand_c, scales):
        u_ref = scales.power_w / scales.thrust_n
        k, m = self.body_drag_n / u_ref**2, self.body_mass_kg(u_ref)
        self._step_target = self.target_m_s
        dt, thrust, u0 = float(stats["duration_s"]), float(stats["thrust_n"]), self.speed_m_s
        counted = min(dt, max(self.episode_duration_s - self.elapsed_s, 0.0))
        if math.isfinite(thrust):
            error = mean_speed_error(u0, thrust, counted, k, m, self._step_target, self.SPEED_BOUNDS)
            u = body_speed_after(u0, thrust, dt, k, m)
            self.speed_m_s = min(max(u, self.SPEED_BOUNDS[0]), self.SPEED_BOUNDS[1])
        else:  # a non-finite thrust (never from a solver that checks its loads) keeps U
            error = abs(u0 - self._step_target)
        self.elapsed_s += dt
        self._step_s = dt
        weight = counted / self.REWARD_INTERVAL_S
        terms = {
            "speed": -self.speed_weight * weight * error / u_ref,
            "net_power": -self.effort_weight
            * weight
            * (stats["input_power_w"] - stats["harvested_power_w"])
            / scales.power_w,
        }
        return float(sum(terms.values())), terms


_TASKS: dict[str, type[Task]] = {}

#: The roles a task can have (:attr:`Task.role`).
TASK_ROLES = ("benchmark", "check")


def register_task(cls: type[Task]) -> type[Task]:
    """Register a :class:`Task` subclass under its ``name`` (new names only) and its ``role``."""
    if not cls.name or cls.name in _TASKS:
        raise ValueError(f"a task needs a new, non-empty name, got {cls.name!r}")
    if cls.role not in TASK_ROLES:
        raise ValueError(f"task {cls.name!r}: role must be one of {TASK_ROLES}, got {cls.role!r}")
    _TASKS[cls.name] = cls
    return cls


def task_class(name: str) -> type[Task]:
    """The registered :class:`Task` subclass called ``name`` (its role and description without
    building it)."""
    if name not in _TASKS:
        raise ValueError(f"task must be one of {tuple(_TASKS)}, got {name!r}")
    return _TASKS[name]


def make_task(name: str, **options: Any) -> Task:
    """The task called ``name`` with the given weights and schedule options."""
    return task_class(name)(**options)


register_task(TradeoffTask)
register_task(ThrustTrackingTask)
register_task(TagTask)
register_task(CruiseTask)

#: The registered task names, in registration order.
TASKS: tuple[str, ...] = tuple(_TASKS)
#: The tasks on which learned policies beat the hand-written rule (role "benchmark"): none yet.
BENCHMARK_TASKS: tuple[str, ...] = tuple(n for n in TASKS if task_class(n).role == "benchmark")
#: The env's task when none is named: following an observed thrust demand, the task whose rule
#: needs the tail's steady map over the whole amplitude range (docs/tasks.md).
DEFAULT_TASK = "thrust_tracking"
