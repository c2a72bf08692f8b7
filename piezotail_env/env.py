"""The Gymnasium environment ``PiezoTail-v0``. No physics here: it drives a solver of the registry
(:func:`piezotail_env.solvers.registry.make_solver`), reports the cycle statistics of
:mod:`piezotail_env.diagnostics` and rewards them through a task of :mod:`piezotail_env.tasks`."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from piezotail_env.config import TailConfig
from piezotail_env.diagnostics import window_statistics
from piezotail_env.kinematics import PitchController
from piezotail_env.simulate import ENV_STEP_KNEE_REDUCED_FREQUENCY, ENV_STEPS_PER_CYCLE, steps_per_cycle
from piezotail_env.solvers.base import Solver, SolverError, Trajectory
from piezotail_env.solvers.registry import FIDELITIES, fidelity_info, make_solver
from piezotail_env.tasks import DEFAULT_TASK, OBSERVED_SPEED_SCALE_M_S, TASKS, RewardScales, Task, make_task
from piezotail_env.validation import check_count, check_nonnegative, check_range, check_real

__all__ = ["FIDELITIES", "TASKS", "PiezoTailEnv"]

#: The default fidelity of the environment.
DEFAULT_FIDELITY = "accurate"
_OBS_CLIP = 10.0
#: the keys ``reset(options=...)`` takes
RESET_OPTIONS = ("initial_action",)


def _as_config(config: TailConfig | dict | None) -> TailConfig:
    """The env's tail: the paper's by default, or a TailConfig (or a dict of its fields)."""
    if config is None:
        return TailConfig()
    if isinstance(config, dict):
        return TailConfig(**config)
    if not isinstance(config, TailConfig):
        raise ValueError(f"config must be a TailConfig or a dict of its fields, got {type(config).__name__}")
    return config


class PiezoTailEnv(gym.Env):
    """A swimming fish tail that harvests energy: choose pitch amplitude, frequency and load.

    ## Description
    A unimorph piezoelectric tail (the paper's Table 1: 90 mm x 90 mm, substrate + MFC layer on a
    load resistor R) is clamped to a root that pitches theta = theta_0 sin(phi), phi_t = 2 pi f,
    while the fish swims at U_inf in water. Each step the agent commands (theta_0, f, R) for the next
    flapping cycle; the simulator (FE beam + circuit + 3D UVLM: linearised by default, nonlinear and
    strongly coupled with ``fidelity="reference"``) returns the
    cycle-averaged thrust, powers and voltage. The agent trades swimming thrust against harvested
    electrical power and the hydrodynamic power it costs.

    ## Action Space
    ``Box(-1, 1, (3,), float32)``, mapped linearly inside the env (out-of-range values are clipped;
    NaN or infinite values raise ``ValueError`` and leave the state unchanged):

    | index | action | min (-1) | max (+1) | unit |
    |---|---|---|---|---|
    | 0 | pitch amplitude theta_0 | ``amplitude_range_deg[0]`` (2) | ``amplitude_range_deg[1]`` (12) | deg |
    | 1 | pitch frequency f | ``frequency_range_hz[0]`` (2) | ``frequency_range_hz[1]`` (13) | Hz |
    | 2 | load resistance R (log scale) | ``resistance_range_ohm[0]`` (1e2) | ``[1]`` (1e8) | Ohm |

    A new command is reached smoothly and phase-continuously over ``transition_cycles`` of the new
    period (theta, theta_t, theta_tt stay continuous). One step lasts ``cycles_per_step`` pitch
    cycles (by phase): step n ends where the root's phase reaches 2 pi n ``cycles_per_step`` (after the
    spin-up), exactly on a variable-step fidelity and to the nearest solver step on a fixed-step one,
    so that windows never drift off the intended phase; observations 3 and 4 give that intended
    phase, the same on every fidelity.

    ## Observation Space
    ``Box(-10, 10, (14,), float32)``; each entry is scaled to order one and clipped to [-10, 10]:

    | index | observation | scaling | unit of the raw value |
    |---|---|---|---|
    | 0-2 | current command (theta_0, f, log10 R) | the action map inverted, [-1, 1] | - |
    | 3, 4 | sin phi, cos phi of the step's intended end phase (see below) | - | - |
    | 5 | mean thrust over the step | / ``thrust_reference_n`` | N |
    | 6 | lateral force amplitude | / (10 ``thrust_reference_n``) | N |
    | 7 | mean input power (eq. 32) | / (``input_power_scale`` ``power_reference_w``) | W |
    | 8 | mean harvested power V^2/R | / ``harvest_reference_w`` | W |
    | 9 | RMS voltage | / 10 V | V |
    | 10 | trailing-edge amplitude ratio A/A_inf | - | - |
    | 11 | trailing-edge slope amplitude | / 0.5 rad | rad |
    | 12 | the task's: price, demand, 2 E/E_max - 1, U_target / 0.33 m/s - 1 (``cruise``) | - | - |
    | 13 | free-stream speed of the next step (the body's speed in ``cruise``) | / 0.33 m/s - 1 | m/s |

    Electrical quantities use the step-averaged voltage (V^n + V^{n+1})/2, the one the trapezoidal
    circuit update (eq. 35) dissipates exactly; nodal values would count the decaying (-1)^n ringing
    of that update after a sudden change of R (when dt >> R C_p) as harvest.

    ## Rewards
    ``tradeoff``: ``thrust_weight * T/T_ref + lambda * P_h/P_h_ref - effort_weight * P_in/P_ref``, the
    harvest's weight lambda = ``harvest_weight`` x a price drawn from ``harvest_price_range`` in
    segments of ``demand_segment_steps`` (observed; :class:`piezotail_env.tasks.TradeoffTask`).
    ``thrust_tracking``: ``-tracking_weight * |T - T_d| / T_ref + harvest_weight * P_h/P_h_ref
    - effort_weight * P_in/P_ref``, with the demand T_d of the step. T_ref = 1/2 rho U^2 b c
    (``thrust_reference_n``, a thrust coefficient of 1), P_ref = 1/2 rho U^3 b c
    (``power_reference_w``), P_h_ref = ``harvest_reference_w`` (10 mW: the order of the paper's harvest
    at its design point, Table 2, so the harvest term is of order one; its marginal value per unit
    thrust coefficient, about 2.6 at 13 Hz, stays below ``tracking_weight`` so that the tracking task
    tracks). ``tag``: ``thrust_weight * T/T_ref - effort_weight * P_in/P_ref - flat_weight * u``, u
    the fraction of the sensor's load that the energy store could not cover in the step
    (:class:`piezotail_env.tasks.TagTask`: a ``store_capacity_j`` store charged by the harvest,
    a hidden load drawn from ``sensor_load_range_w`` in segments of ``demand_segment_steps``).
    ``cruise``: ``-(dt / 0.1 s) (speed_weight * e / U_ref + effort_weight * (P_in - P_h) / P_ref)``,
    the cost over the step's duration dt: the tail propels a body of drag ``body_drag_n`` at U_ref =
    U_inf and speed time constant ``body_time_constant_s``, the target speed drawn from
    ``target_speed_range`` and held for ``target_hold_s`` seconds, e the mean of |U - U_target| over
    the step, and the next step swims at the body's speed; the task ends the episode (truncated)
    after ``episode_duration_s`` seconds (:class:`piezotail_env.tasks.CruiseTask`; fidelities whose
    flow speed can change only).
    ``info`` carries every term, and the tag's ``stored_energy_j``, ``state_of_charge``,
    ``sensor_load_w`` and ``uncovered_energy_j``, the tradeoff's ``harvest_price``, the cruise's
    ``speed_m_s``, ``target_speed_m_s`` and ``elapsed_s``.

    ## Starting State
    The tail at rest in still relative flow; the initial command is drawn uniformly from the action
    space with ``self.np_random`` and held for ``spin_up_cycles`` cycles (not counted as a step).

    ## Episode End
    Truncation by the ``TimeLimit`` wrapper of the registration (``max_episode_steps``), or by the
    task (``cruise``: after ``episode_duration_s`` of swimming).
    ``terminated`` only when the solver fails (no convergence or a non-finite state): then
    ``info["solver_failed"] = True`` and the reward is ``-failure_penalty``; call ``reset()``.

    ## Arguments
    ``task`` ("thrust_tracking": ``piezotail_env.tasks.DEFAULT_TASK``), ``fidelity`` ("accurate",
    the default: the nonlinear UVLM with one lattice per step in one numba call per interval, ~75
    env steps/s per core, within the accuracy targets of the reference at its own time step and at
    the environment's, docs/accurate.md;
    "fast": the linearised frozen-wake UVLM, ~600 env steps/s per core, exact to first order but
    overstating the in-water resonance at large amplitude, docs/fast.md; "medium": the nonlinear
    UVLM with a coarsened far wake and a looser Newton tolerance, within ~1-2 % of the reference,
    2.5-7x faster than it, docs/medium.md; "reference": the nonlinear UVLM, about one env step per
    second; the names come from ``piezotail_env.solvers.FIDELITIES``), ``config`` (a TailConfig or
    a dict of TailConfig fields), ``cycles_per_step`` (1.0), ``transition_cycles`` (0.5), ``spin_up_cycles``
    (2.0), ``steps_per_cycle`` (48: solver steps per flapping cycle on a fidelity with a variable
    time step, e.g. "accurate", up to the reduced frequency ``step_knee_reduced_frequency`` (7.0),
    growing in proportion to k above it, :func:`piezotail_env.steps_per_cycle`; on the other
    fidelities, per cycle at the highest frequency, a fixed step), the
    action ranges above, ``thrust_weight`` (1.0), ``harvest_weight`` (1.0), ``effort_weight`` (0.2),
    ``tracking_weight`` (4.0), ``thrust_demand_range`` ((0.1, 0.8), thrust coefficients),
    ``demand_segment_steps`` ((6, 16)), ``store_capacity_j`` (0.04), ``sensor_load_range_w``
    ((0.002, 0.04)), ``flat_weight`` (2.0), ``harvest_price_range`` ((0.0, 0.3)), ``target_speed_range``
    ((0.22, 0.42), m/s), ``speed_weight`` (4.0), ``body_drag_n`` (0.3), ``body_time_constant_s`` (1.0),
    ``target_hold_s`` ((0.5, 1.2), s), ``episode_duration_s`` (4.8, s),
    ``flow_speed_range`` (None = the config's U_inf; a task that sets the speed takes None),
    ``harvest_reference_w`` (1e-2), ``input_power_scale`` (5.0), ``failure_penalty`` (10.0),
    ``render_mode`` (None; "rgb_array": ``render()`` returns the current frame; "rgb_array_list":
    the frames drawn during the steps since the last call, the form
    ``gymnasium.wrappers.RecordVideo`` records; "human": a window), ``render_frames_per_cycle``
    (8: frames per flapping cycle in "rgb_array_list" and "human").

    ## Version History
    * v0: first version; ``fidelity="fast"`` is the default (the reference UVLM with
      ``fidelity="reference"``); ``fidelity="accurate"`` added, on which every cycle has
      ``steps_per_cycle`` steps. Amplitude observations (6, 10, 11) include the step's start
      sample with a parabolic peak refinement (``piezotail_env.diagnostics``). Observation 7 (input
      power) is divided by ``input_power_scale`` = 5: at 1 (the earlier scale) it was clipped at 10
      in 20 % of random steps on the linear model, 11 % on the accurate one; at 5 never (largest
      5.5 in 1,500 random steps). ``render_mode="rgb_array_list"``.
    * v0, default fidelity "accurate" (was "fast"): the linear model overstated the thrust by up
      to 4.8x and the harvest by up to 3.7x around the in-water resonance at the paper's 8 deg
      (docs/fast.md), where policies go; ``fidelity="fast"`` keeps it. On a variable-step fidelity
      the steps per cycle grow in proportion to k above ``step_knee_reduced_frequency`` = 7. The
      ``tag`` task (an energy store with a hidden sensor load); observation 12 is the task's own
      observation (the tag's state of charge).
    * v0, ``tradeoff`` redesigned: the harvest's weight is ``harvest_weight`` x a price that changes
      in segments along the episode (``harvest_price_range``, default 0-0.3) and is observation 12.
      With a fixed weight the task's optimum was a constant command at the action bounds (a sweep,
      not an RL problem); ``harvest_price_range=(1, 1)`` gives the earlier reward (observation 12 is
      then 1, not 0).
    * v0, steps end on the intended phase: step n ends where the phase reaches its intended value
      (before, each step ran ``cycles_per_step`` cycles from where the last one had stopped, so on a
      fixed-step fidelity the windows drifted by up to half a solver step per step), and
      observations 3, 4 give the intended phase (before, the solver's phase: (0, 1) to 1e-4 on
      "accurate" but drifting on "reference", which a policy's observation normalisation,
      fitted on "accurate", blew up by 300x).
    * v0, ``tag`` redesigned: a 40 mJ store and a 2-40 mW load (were 20 mJ, 5-30 mW). With the
      narrower range one gait (6 deg, 13 Hz, whose 15 mW harvest is near the mean load) served
      every load, so knowing the hidden load was worth 8 % of the return; over 2-40 mW the gait
      depends on the load, and a policy that infers it can gain about 15 % over the best policy of
      the state of charge alone (benchmarks/task_headroom.py). ``store_capacity_j=0.02,
      sensor_load_range_w=(0.005, 0.03)`` give the earlier task.
    * v0, default task "thrust_tracking" (was "tradeoff"): on ``tradeoff`` the price rule is optimal
      to 0.7 % (a contextual bandit), so ``gym.make("PiezoTail-v0")`` now gives a task on which
      learned policies beat the hand-written rule; ``task="tradeoff"`` keeps the earlier default.
      Each task has a ``role``, "benchmark" or "check" (docs/tasks.md).
    * v0, ``cruise`` in seconds: each step's reward is its cost over its duration (per 0.1 s, the
      speed error averaged over the step), the target is held ``target_hold_s`` seconds and the
      task ends the episode after ``episode_duration_s``. Before, each step counted once whatever
      its length 1/f and the error was sampled at its end, so a policy gained by slowing its gait
      where the error was large (the pretrained policy's +4.9 over the rule per episode was -0.014
      per unit of time).
    """

    #: render_fps: one frame per env step in real time at the lowest frequency of the default range
    #: (an instance sets it from its own range and cycles_per_step)
    metadata = {"render_modes": ["rgb_array", "rgb_array_list", "human"], "render_fps": 2}

    def __init__(
        self,
        task: str = DEFAULT_TASK,
        fidelity: str = DEFAULT_FIDELITY,
        config: TailConfig | dict | None = None,
        cycles_per_step: float = 1.0,
        transition_cycles: float = 0.5,
        spin_up_cycles: float = 2.0,
        steps_per_cycle: int = ENV_STEPS_PER_CYCLE,
        step_knee_reduced_frequency: float = ENV_STEP_KNEE_REDUCED_FREQUENCY,
        amplitude_range_deg: tuple[float, float] = (2.0, 12.0),
        frequency_range_hz: tuple[float, float] = (2.0, 13.0),
        resistance_range_ohm: tuple[float, float] = (1e2, 1e8),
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
        flow_speed_range: tuple[float, float] | None = None,
        harvest_reference_w: float = 1e-2,
        input_power_scale: float = 5.0,
        failure_penalty: float = 10.0,
        render_mode: str | None = None,
        render_frames_per_cycle: int = 8,
    ) -> None:
        #: every cycle gets steps_per_cycle steps where the fidelity can vary its step
        self._variable_dt = fidelity_info(fidelity).variable_time_step
        if not isinstance(task, (str, Task)):
            raise ValueError(f"task must be one of {TASKS} or a Task, got {task!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, "
                             f"got {render_mode!r}")  # fmt: skip
        config = _as_config(config)
        cycles_per_step = check_real("cycles_per_step", cycles_per_step, 0.25, 20.0)
        transition_cycles = check_real("transition_cycles", transition_cycles, 0.0, 5.0)
        spin_up_cycles = check_real("spin_up_cycles", spin_up_cycles, 0.0, 50.0)
        steps_per_cycle = check_count("steps_per_cycle", steps_per_cycle, 8, 1000)
        step_knee = check_real("step_knee_reduced_frequency", step_knee_reduced_frequency, 0.1, 1e3)
        if isinstance(task, Task):
            self.task = task
        else:
            self.task = make_task(
                task, thrust_weight=thrust_weight, harvest_weight=harvest_weight, effort_weight=effort_weight,
                tracking_weight=tracking_weight, thrust_demand_range=thrust_demand_range,
                demand_segment_steps=demand_segment_steps, store_capacity_j=store_capacity_j,
                sensor_load_range_w=sensor_load_range_w, flat_weight=flat_weight,
                harvest_price_range=harvest_price_range, target_speed_range=target_speed_range,
                speed_weight=speed_weight, body_drag_n=body_drag_n, body_time_constant_s=body_time_constant_s,
                target_hold_s=target_hold_s, episode_duration_s=episode_duration_s,
            )  # fmt: skip
        #: the swimming speeds the task sets along an episode (m/s); None: the episode's throughout
        self._speed_bounds = self.task.flow_speed_bounds()
        if self._speed_bounds is not None:
            speed_fidelities = tuple(n for n in FIDELITIES if fidelity_info(n).variable_flow_speed)
            if not fidelity_info(fidelity).variable_flow_speed:
                raise ValueError(f"task {self.task.name!r} changes the swimming speed along an episode: "
                                 f"fidelity must be one of {speed_fidelities}, got {fidelity!r}")  # fmt: skip
            if flow_speed_range is not None:
                raise ValueError(f"task {self.task.name!r} sets the swimming speed itself: flow_speed_range "
                                 f"must be None, got {flow_speed_range!r}")  # fmt: skip
        self.fidelity = fidelity
        self.base_config = config
        #: the episode's configuration (the flow speed may be drawn at reset; the reward's and the
        #: observations' scales); the base one until then
        self.episode_config = config
        #: the configuration of the current step: the episode's, at the speed the task sets
        self.config = config
        self.cycles_per_step = float(cycles_per_step)
        self.transition_cycles = float(transition_cycles)
        self.spin_up_cycles = float(spin_up_cycles)
        self.steps_per_cycle = steps_per_cycle
        self.step_knee_reduced_frequency = step_knee
        self.amplitude_range_deg = check_range("amplitude_range_deg", amplitude_range_deg, 0.1, 30.0)
        self.frequency_range_hz = check_range("frequency_range_hz", frequency_range_hz, 0.1, 25.0)
        self.resistance_range_ohm = check_range("resistance_range_ohm", resistance_range_ohm, 1e-3, 1e15)
        self.flow_speed_range = None
        if flow_speed_range is not None:
            self.flow_speed_range = check_range("flow_speed_range", flow_speed_range, 0.01, 5.0)
        #: scale of observation 8 and of the harvest reward (W): a finite power, 1 nW to 1 kW
        self.harvest_reference_w = check_real("harvest_reference_w", harvest_reference_w, 1e-9, 1e3)
        #: observation 7 is the input power over input_power_scale * power_reference_w (5: the
        #: action range's input power stays below 6 reference powers x 5, so it is not clipped)
        self.input_power_scale = check_real("input_power_scale", input_power_scale, 1e-3, 1e3)
        self.failure_penalty = check_nonnegative("failure_penalty", failure_penalty)
        self.render_mode = render_mode
        #: frames drawn per flapping cycle during a step (render_mode "rgb_array_list" or "human")
        self.render_frames_per_cycle = check_count("render_frames_per_cycle", render_frames_per_cycle, 1, 100)
        self._frames: list[np.ndarray] = []

        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_space = spaces.Box(-_OBS_CLIP, _OBS_CLIP, shape=(14,), dtype=np.float32)
        self.metadata = dict(self.metadata)
        if render_mode in ("rgb_array_list", "human"):  # real time at the lowest frequency of the range
            self.metadata["render_fps"] = max(
                1, round(min(self.frequency_range_hz) * self.render_frames_per_cycle)
            )
        else:  # one frame per env step
            self.metadata["render_fps"] = max(1, round(min(self.frequency_range_hz) / self.cycles_per_step))
        self._solver: Solver | None = None
        self._solver_key = None
        self._failed: bool | None = None  # None until the first reset()
        self._last_stats: dict | None = None
        self._renderer = None

    # ------------------------------------------------------------------ mapping
    def action_to_command(self, action: np.ndarray) -> tuple[float, float, float]:
        """(theta_0 in deg, f in Hz, R in Ohm) of an action in [-1, 1]^3 (clipped)."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        u = 0.5 * (a + 1.0)
        amp = self.amplitude_range_deg[0] + u[0] * (self.amplitude_range_deg[1] - self.amplitude_range_deg[0])
        f = self.frequency_range_hz[0] + u[1] * (self.frequency_range_hz[1] - self.frequency_range_hz[0])
        lr0, lr1 = (math.log10(r) for r in self.resistance_range_ohm)
        r = 10.0 ** (lr0 + u[2] * (lr1 - lr0))
        return float(amp), float(f), float(r)

    def command_to_action(
        self, amplitude_deg: float, frequency_hz: float, resistance_ohm: float
    ) -> np.ndarray:
        """Inverse of :meth:`action_to_command` (float32, in [-1, 1])."""
        lr0, lr1 = (math.log10(r) for r in self.resistance_range_ohm)
        a0, a1 = self.amplitude_range_deg
        f0, f1 = self.frequency_range_hz
        u = np.array([
            (amplitude_deg - a0) / (a1 - a0),
            (frequency_hz - f0) / (f1 - f0),
            (math.log10(resistance_ohm) - lr0) / (lr1 - lr0),
        ])  # fmt: skip
        return np.clip(2.0 * u - 1.0, -1.0, 1.0).astype(np.float32)

    # ------------------------------------------------------------------ references
    @property
    def thrust_reference_n(self) -> float:
        c = self.episode_config
        return 0.5 * c.fluid_density * c.freestream_speed_m_s**2 * c.span_m * c.chord_m

    @property
    def power_reference_w(self) -> float:
        return self.thrust_reference_n * self.episode_config.freestream_speed_m_s

    # ------------------------------------------------------------------ episode
    @property
    def task_name(self) -> str:
        """The registered name of the task (``env.task`` is the task object)."""
        return self.task.name

    @property
    def reward_scales(self) -> RewardScales:
        return RewardScales(self.thrust_reference_n, self.power_reference_w, self.harvest_reference_w)

    @property
    def solver(self) -> Solver | None:
        """The solver of the current episode (None before the first reset)."""
        return self._solver

    @property
    def command(self) -> tuple[float, float, float]:
        """The current command (theta_0 in deg, f in Hz, R in Ohm)."""
        return self._command

    @property
    def time_s(self) -> float:
        """Simulated time since the reset (s)."""
        return self._t

    def root_pitch(self) -> tuple[float, float, float]:
        """(theta, theta_t, theta_tt) of the root now (rad, rad/s, rad/s^2)."""
        return tuple(float(x) for x in self._ctrl.evaluate(self._t))  # type: ignore[return-value]

    @property
    def last_statistics(self) -> dict | None:
        """The cycle statistics of the last successful step (None after a reset)."""
        return self._last_stats

    def cycle_steps(self, config: TailConfig, frequency_hz: float) -> int:
        """Solver steps per cycle at frequency_hz on a variable-step fidelity
        (:func:`piezotail_env.steps_per_cycle` with this env's minimum and knee)."""
        return steps_per_cycle(config, frequency_hz, self.steps_per_cycle, self.step_knee_reduced_frequency)

    def _make_solver(self, config: TailConfig) -> Solver:
        f_max = self.frequency_range_hz[1]
        options: dict = {}
        slowest = config
        if self._speed_bounds is not None:  # the wake buffer and the step for the slowest speed
            u_min = min(self._speed_bounds[0], config.freestream_speed_m_s)
            options["min_flow_speed"] = u_min
            slowest = config.replace(freestream_speed_m_s=u_min)
        dt = 1.0 / (f_max * (self.cycle_steps(slowest, f_max) if self._variable_dt else self.steps_per_cycle))
        key = (config, dt)
        if self._solver is None or self._solver_key != key:
            if self._variable_dt:
                options["min_time_step"] = dt
            self._solver = make_solver(self.fidelity, config, dt, 1e4, fluid="uvlm", **options)
            self._solver_key = key
        return self._solver

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options must be None or a dict, got {options!r}")
        unknown = sorted(set(options or {}) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; the options are {list(RESET_OPTIONS)}")
        super().reset(seed=seed)
        options = options or {}
        rng = self.np_random
        cfg = self.base_config
        if self.flow_speed_range is not None:
            cfg = cfg.replace(freestream_speed_m_s=float(rng.uniform(*self.flow_speed_range)))
        self.episode_config = self.config = cfg
        solver = self._make_solver(cfg)
        if "initial_action" in options:
            a0 = self.validate_action(options["initial_action"])
        else:
            a0 = rng.uniform(-1.0, 1.0, size=3)
        amp, f, r = self.action_to_command(a0)
        self._command = (amp, f, r)
        solver.set_load_resistance(r)
        self._level = solver.reset(0.0)
        self._t = 0.0
        self._phase_end = 0.0  # the intended phase at the end of the last step (rad)
        self._ctrl = PitchController(0.0, f)
        self._ctrl.command(0.0, math.radians(amp), f, transition_s=max(self.spin_up_cycles, 0.5) * 0.5 / f)
        self._steps = 0
        self.task.reset(rng)
        self._apply_flow_speed()
        self._failed = False
        self._frames = []
        self._last_stats = None
        stats = self._advance(self.spin_up_cycles) if self.spin_up_cycles > 0 else self._zero_stats()
        if stats.get("solver_failed"):
            # never crash a training run: the first step() then ends the episode with the penalty
            self._failed = True
            gym.logger.warn(f"PiezoTail: the solver failed during the spin-up ({stats['failure_reason']})")
            stats = {**self._zero_stats(), **stats}
        obs = self._observation(stats)
        return obs, self._info(stats, {})

    def thrust_demand_coefficient(self) -> float:
        """Current thrust demand of the task as a thrust coefficient (0 if it has none)."""
        return self.task.demand_coefficient()

    def validate_action(self, action) -> np.ndarray:
        """``action`` as a float64 array of shape (3,), or ValueError naming what is wrong (dtype,
        shape, a non-finite entry); out-of-range values are left to :meth:`action_to_command`."""
        raw = np.asarray(action)
        if raw.dtype.kind not in "iuf":  # not bool, complex, strings or objects
            raise ValueError(f"action must be an array of 3 real numbers, got dtype {raw.dtype} ({action!r})")
        a = raw.astype(np.float64)
        if a.shape != (3,):
            raise ValueError(f"action must have shape (3,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a!r}")
        return a

    def step(self, action):
        if self._failed is None:
            raise RuntimeError("PiezoTailEnv: call reset() before step()")
        a = self.validate_action(action)
        if self._failed:  # the solver failed (in the spin-up): end the episode, training goes on
            stats = {**self._zero_stats(), "solver_failed": True,
                     "failure_reason": "the solver failed earlier in this episode"}  # fmt: skip
            return (self._observation(self._zero_stats()), -float(self.failure_penalty), True, False,
                    self._info(stats, {"failure": -self.failure_penalty}))  # fmt: skip
        amp, f, r = self.action_to_command(a)
        self._command = (amp, f, r)
        self._solver.set_load_resistance(r)
        self._ctrl.command(self._t, math.radians(amp), f, transition_s=self.transition_cycles / f)
        self._apply_flow_speed()
        demand_c = self.thrust_demand_coefficient()
        stats = self._advance(self.cycles_per_step)
        self._steps += 1
        if stats.get("solver_failed"):
            self.task.after_step(self.np_random)
            self._failed = True
            obs = self._observation(self._zero_stats())
            info = self._info({**self._zero_stats(), **stats}, {"failure": -self.failure_penalty})
            return obs, -float(self.failure_penalty), True, False, info
        self._last_stats = stats
        # the reward of the step's own schedule (demand, load), then the schedule moves on
        reward, terms = self.task.reward(stats, demand_c, self.reward_scales)
        self.task.after_step(self.np_random)
        obs = self._observation(stats)
        info = self._info(stats, terms)
        info["thrust_demand_n"] = demand_c * self.thrust_reference_n
        return obs, float(reward), False, self.task.truncated(), info

    # ------------------------------------------------------------------ physics loop
    def _apply_flow_speed(self) -> None:
        """The solver swims the next step at the task's speed (a task that sets none: unchanged)."""
        u = self.task.flow_speed_m_s()
        solver = self._solver
        if u is None or solver is None:
            return
        if u != solver.config.freestream_speed_m_s:  # the solver may still swim the last episode's speed
            solver.set_flow_speed(u)  # type: ignore[attr-defined]  # checked: variable_flow_speed
        if u != self.config.freestream_speed_m_s:
            self.config = self.episode_config.replace(freestream_speed_m_s=float(u))

    def _next_flow_speed(self) -> float:
        """The swimming speed of the next step (m/s): the task's, else the episode's."""
        u = self.task.flow_speed_m_s()
        return self.config.freestream_speed_m_s if u is None else float(u)

    def _zero_stats(self) -> dict:
        keys = ("thrust_n", "lateral_force_amplitude_n", "input_power_w", "fluid_power_w",
                "harvested_power_w", "voltage_rms_v", "tip_amplitude_ratio", "te_slope_amplitude_rad",
                "mean_newton_iterations", "duration_s")  # fmt: skip
        return dict.fromkeys(keys, 0.0)

    def _advance(self, cycles: float) -> dict:
        """March the solver until the root's phase reaches the step's intended end (the previous one +
        2 pi * cycles; to the nearest solver step on a fixed-step fidelity, so that windows never
        drift off it); the window's statistics."""
        solver, ctrl = self._solver, self._ctrl
        dt = solver.dt
        phase_end = self._phase_end + 2.0 * math.pi * cycles
        t_end = ctrl.time_to_phase(self._t, phase_end)
        if self._variable_dt:  # cycle_steps(f) steps in every cycle of frequency f
            window_cycles = (phase_end - float(ctrl.phase(self._t))) / (2.0 * math.pi)
            f_mean = window_cycles / (t_end - self._t)
            # rounded down: the step never falls below the solver's min_time_step (set at f_max)
            n = max(1, int(window_cycles * self.cycle_steps(self.config, f_mean) + 1e-9))
            dt = (t_end - self._t) / n
            solver.set_time_step(dt)  # type: ignore[attr-defined]
        else:
            n = max(1, int(round((t_end - self._t) / dt)))
        t = self._t + dt * np.arange(1, n + 1)
        th, thd, thdd = ctrl.evaluate(t)
        theta_start = float(ctrl.evaluate(self._t)[0])
        try:
            if self.render_mode in ("rgb_array_list", "human"):
                window = self._advance_drawing(t, th, thd, thdd, cycles)
            else:
                window = solver.advance(th, thd, thdd)
        except (SolverError, FloatingPointError, ZeroDivisionError, np.linalg.LinAlgError) as exc:
            out = self._zero_stats()
            out["solver_failed"] = True
            out["failure_reason"] = f"{type(exc).__name__}: {exc}"
            return out
        stats = window_statistics(window, th, self._level, theta_start, self.config,
                                  solver.load_resistance_ohm, math.radians(self._command[0]))  # fmt: skip
        self._t = float(t[-1])
        self._phase_end = phase_end
        self._level = Trajectory(**{k: v[-1:] for k, v in vars(window).items()})
        stats["duration_s"] = n * dt
        return stats

    # ------------------------------------------------------------------ outputs
    def _observation(self, st: dict) -> np.ndarray:
        amp, f, r = self._command
        cmd = self.command_to_action(amp, f, r).astype(np.float64)
        ph = self._phase_end  # the same on every fidelity (the solver's end is within half a step)
        obs = np.array([
            cmd[0], cmd[1], cmd[2], math.sin(ph), math.cos(ph),
            st["thrust_n"] / self.thrust_reference_n,
            st["lateral_force_amplitude_n"] / (10.0 * self.thrust_reference_n),
            st["input_power_w"] / (self.input_power_scale * self.power_reference_w),
            st["harvested_power_w"] / self.harvest_reference_w,
            st["voltage_rms_v"] / 10.0,
            st["tip_amplitude_ratio"],
            st["te_slope_amplitude_rad"] / 0.5,
            self.task.observation(),
            self._next_flow_speed() / OBSERVED_SPEED_SCALE_M_S - 1.0,
        ])  # fmt: skip
        obs = np.nan_to_num(obs, nan=0.0, posinf=_OBS_CLIP, neginf=-_OBS_CLIP)
        return np.clip(obs, -_OBS_CLIP, _OBS_CLIP).astype(np.float32)

    def _info(self, st: dict, terms: dict) -> dict:
        amp, f, r = self._command
        p_in = st["input_power_w"]
        info = {
            "pitch_amplitude_deg": amp,
            "frequency_hz": f,
            "load_resistance_ohm": r,
            "reduced_frequency": self.config.reduced_frequency(f),
            "thrust_n": st["thrust_n"],
            "lateral_force_amplitude_n": st["lateral_force_amplitude_n"],
            "input_power_w": p_in,
            "fluid_power_w": st["fluid_power_w"],
            "harvested_power_w": st["harvested_power_w"],
            "propulsive_power_w": st["thrust_n"] * self.config.freestream_speed_m_s,
            "voltage_rms_v": st["voltage_rms_v"],
            "propulsive_efficiency": (st["thrust_n"] * self.config.freestream_speed_m_s / p_in)
            if p_in > 0
            else 0.0,
            "tip_amplitude_ratio": st["tip_amplitude_ratio"],
            "te_slope_amplitude_rad": st["te_slope_amplitude_rad"],
            "newton_iterations": st["mean_newton_iterations"],
            "flow_speed_m_s": self.config.freestream_speed_m_s,
            "time_s": self._t,
            "solver_failed": bool(st.get("solver_failed", False)),
        }
        info = {k: (float(v) if isinstance(v, (np.floating, np.integer)) else v) for k, v in info.items()}
        if "failure_reason" in st:
            info["failure_reason"] = st["failure_reason"]
        info.update({k: float(v) for k, v in self.task.info().items()})
        info.update({f"reward_{k}": float(v) for k, v in terms.items()})
        return info

    # ------------------------------------------------------------------ rendering
    def _advance_drawing(self, t, th, thd, thdd, cycles: float) -> Trajectory:
        """``solver.advance`` in ``render_frames_per_cycle`` chunks per cycle with a frame after each
        (the same steps: the physics does not depend on the chunking)."""
        n = t.shape[0]
        n_frames = max(1, int(round(cycles * self.render_frames_per_cycle)))
        bounds = np.unique(np.round(np.linspace(0, n, n_frames + 1)).astype(int))
        parts = []
        t_now = self._t
        try:
            for i0, i1 in zip(bounds[:-1], bounds[1:], strict=True):
                parts.append(self._solver.advance(th[i0:i1], thd[i0:i1], thdd[i0:i1]))  # type: ignore[union-attr]
                self._t = float(t[i1 - 1])  # the frame's time (restored below; _advance sets the end)
                self._draw()
        finally:
            self._t = t_now
        return Trajectory.concatenate(parts)

    def _draw(self) -> None:
        from piezotail_env import render as _render  # lazy: headless training never loads it

        frame = _render.render_frame(self)
        if self.render_mode == "human":
            if self._renderer is None:
                self._renderer = _render.HumanWindow()
            self._renderer.show(frame)
        else:
            self._frames.append(frame)

    def render(self):
        """ "rgb_array": the current frame; "rgb_array_list": the frames drawn since the last call
        (``render_frames_per_cycle`` per cycle of every step and of the spin-up); "human": shows the
        current frame (steps draw theirs as they run)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array', "
                            "'rgb_array_list' or 'human'")  # fmt: skip
            return None
        if self.render_mode == "rgb_array_list":
            frames, self._frames = self._frames, []
            return frames
        if self.render_mode == "human":
            self._draw()
            return None
        from piezotail_env import render as _render

        return _render.render_frame(self)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state
