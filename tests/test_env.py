"""PiezoTail-v0: API contract, determinism, vectorisation, bad input, failure handling.

A coarse lattice keeps these tests fast; the physics is the same code as simulate() (checked by
test_constant_command_reproduces_simulate).
"""

import math
import pickle
import tracemalloc

import gymnasium as gym
import numpy as np
import pytest

import piezotail_env as pt
from piezotail_env.env import PiezoTailEnv
from piezotail_env.solvers.reference import ConvergenceError

FAST = {"config": {"n_chordwise": 4, "n_spanwise": 4, "n_elements": 4}, "steps_per_cycle": 16,
        "spin_up_cycles": 0.5}  # fmt: skip


def make(**kw):
    return PiezoTailEnv(**{**FAST, **kw})


@pytest.mark.parametrize("task", ["tradeoff", "thrust_tracking"])
def test_gymnasium_and_sb3_checkers_pass(task):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    check_env(make(task=task), skip_render_check=True)
    sb3_check_env(make(task=task), warn=True)


def test_registration_and_make_by_module_path():
    env = gym.make("piezotail_env:PiezoTail-v0", **FAST)
    assert env.spec.max_episode_steps == 64
    assert isinstance(env.unwrapped, PiezoTailEnv)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert type(r) is float and type(term) is bool and type(trunc) is bool
    for key in ("thrust_n", "harvested_power_w", "input_power_w", "voltage_rms_v", "propulsive_efficiency",
                "newton_iterations", "reward_tracking", "reward_harvest", "reward_effort"):  # fmt: skip
        assert key in info and math.isfinite(info[key])


def rollout(env, seed, n=4):
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(n):
        obs, r, *_ = env.step(env.action_space.sample())
        out.append(np.append(obs, r))
    return out


@pytest.mark.parametrize("task", ["tradeoff", "thrust_tracking"])
def test_same_seed_same_trajectory(task):
    a = rollout(make(task=task), seed=7)
    b = rollout(make(task=task), seed=7)
    c = rollout(make(task=task), seed=8)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


def test_pickle_round_trip_continues_identically():
    env = make()
    env.reset(seed=3)
    env.step(np.array([0.2, -0.1, 0.5], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    act = np.array([-0.4, 0.3, 0.0], dtype=np.float32)
    o1, r1, *_ = env.step(act)
    o2, r2, *_ = clone.step(act)
    np.testing.assert_array_equal(o1, o2)
    assert r1 == r2


def test_sb3_subproc_vec_env_with_two_workers():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = make_vec_env(PiezoTailEnv, n_envs=2, seed=0, env_kwargs=FAST, vec_env_cls=SubprocVecEnv)
    try:
        obs = venv.reset()
        assert obs.shape == (2, 14) and obs.dtype == np.float32
        obs, rew, done, infos = venv.step(np.zeros((2, 3), dtype=np.float32))
        assert rew.shape == (2,) and all("thrust_n" in i for i in infos)
    finally:
        venv.close()


def test_gymnasium_async_vector_env():
    envs = gym.make_vec("PiezoTail-v0", num_envs=2, vectorization_mode="async", **FAST)
    try:
        obs, _ = envs.reset(seed=0)
        assert obs.shape == (2, 14)
        obs, rew, term, trunc, _ = envs.step(np.zeros((2, 3), dtype=np.float32))
        assert rew.shape == (2,) and not term.any()
    finally:
        envs.close()


@pytest.mark.parametrize("fidelity,rtol", [("fast", 1e-12), ("medium", 1e-12), ("reference", 1e-12)])
def test_constant_command_reproduces_simulate(fidelity, rtol):
    """The env adds no physics: a held command gives simulate()'s statistics to round-off, when
    simulate() follows the env's root pitch (the spin-up ramp of its PitchController) at its dt."""
    from piezotail_env.kinematics import PitchController

    env = make(spin_up_cycles=6.0, transition_cycles=0.0, fidelity=fidelity, steps_per_cycle=30)
    action = np.zeros(3, dtype=np.float32)  # 7 deg, 7.5 Hz, 1e5 Ohm exactly: 52 solver steps per cycle
    env.reset(seed=0, options={"initial_action": action})
    for _ in range(3):
        _, _, _, _, info = env.step(action)
    amp, f, r = env.command
    assert (amp, f, r) == (7.0, 7.5, 1e5)
    pitch = PitchController(0.0, f)
    pitch.command(0.0, math.radians(amp), f, transition_s=3.0 / f)  # the env's 6-cycle spin-up
    dt = 1.0 / (env.frequency_range_hz[1] * env.steps_per_cycle)
    res = pt.simulate(env.config, f, amp, r, cycles=9, fluid="uvlm", dt=dt, average_cycles=1,
                      fidelity=fidelity, motion=pitch)  # fmt: skip
    s = res.summary()
    for key in ("thrust_n", "harvested_power_w", "input_power_w", "fluid_power_w", "voltage_rms_v",
                "te_slope_amplitude_rad", "tip_amplitude_ratio"):  # fmt: skip
        assert info[key] == pytest.approx(s[key], rel=rtol), key
    assert info["lateral_force_amplitude_n"] == pytest.approx(
        s["lateral_force_coefficient_amplitude"] * env.thrust_reference_n, rel=rtol
    )


@pytest.mark.parametrize("cycles_per_step", [1.0, 0.75])
def test_steps_end_on_the_intended_phase_on_every_fidelity(cycles_per_step):
    """Step n ends where the root's phase reaches 2 pi n cycles_per_step: exactly on the variable-step
    fidelity, within half a solver step on the fixed-step ones (no drift, at frequencies whose cycle is
    not a whole number of steps), and observations 3, 4 are that phase on every fidelity."""
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, (12, 3)).astype(np.float32)
    phases = {}
    for fidelity in ("accurate", "fast"):
        env = make(fidelity=fidelity, cycles_per_step=cycles_per_step)
        env.reset(seed=1, options={"initial_action": actions[0]})
        seen = []
        for n, a in enumerate(actions, start=1):
            obs, *_ = env.step(a)
            intended = 2 * math.pi * (n * cycles_per_step + env.spin_up_cycles)
            solver_phase = float(env._ctrl.phase(env._t))
            half_step = math.pi * float(env._ctrl.frequency(env._t)) * env._solver.dt
            slack = 1e-9 if fidelity == "accurate" else half_step + 1e-9
            assert abs(solver_phase - intended) <= slack, (fidelity, n)
            np.testing.assert_allclose(obs[3:5], [math.sin(intended), math.cos(intended)], atol=1e-6)
            seen.append(obs[3:5])
        phases[fidelity] = np.array(seen)
    np.testing.assert_array_equal(phases["accurate"], phases["fast"])


def test_the_reference_scales_are_defined_before_the_first_reset():
    env = make()
    c = env.base_config
    assert env.thrust_reference_n == 0.5 * c.fluid_density * c.freestream_speed_m_s**2 * c.span_m * c.chord_m
    assert env.power_reference_w == env.thrust_reference_n * c.freestream_speed_m_s


def test_out_of_range_actions_are_clipped():
    env = make()
    assert env.action_to_command(np.array([5.0, -7.0, 2.0])) == pytest.approx((12.0, 2.0, 1e8))


@pytest.mark.parametrize(
    "bad", [np.array([np.nan, 0, 0]), np.array([0, np.inf, 0]), np.zeros(2), np.zeros((1, 3))]
)
def test_bad_actions_raise_and_leave_the_state_intact(bad):
    env = make()
    env.reset(seed=1)
    ref = make()
    ref.reset(seed=1)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)
    act = np.array([0.1, 0.1, 0.1], dtype=np.float32)
    np.testing.assert_array_equal(env.step(act)[0], ref.step(act)[0])


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"task": "race"}, "task"),
        ({"fidelity": "cfd"}, "fidelity"),
        ({"amplitude_range_deg": (12.0, 2.0)}, "amplitude_range_deg"),
        ({"frequency_range_hz": (2.0, 99.0)}, "frequency_range_hz"),
        ({"resistance_range_ohm": (0.0, 1e8)}, "resistance_range_ohm"),
        ({"thrust_weight": -1.0}, "thrust_weight"),
        ({"harvest_weight": math.nan}, "harvest_weight"),
        ({"cycles_per_step": 0.0}, "cycles_per_step"),
        ({"steps_per_cycle": 4}, "steps_per_cycle"),
        ({"config": {"chord_m": -1.0}}, "chord_m"),
        ({"config": 3}, "config"),
        ({"flow_speed_range": (0.3,)}, "flow_speed_range"),
        ({"demand_segment_steps": (5, 2)}, "demand_segment_steps"),
        ({"render_mode": "ascii"}, "render_mode"),
    ],
)
def test_invalid_kwargs_raise_clear_errors(kwargs, name):
    with pytest.raises(ValueError, match=name):
        make(**kwargs)


@pytest.mark.parametrize("fidelity", ["fast", "reference"])
def test_solver_failure_terminates_with_penalty_and_the_run_goes_on(monkeypatch, fidelity):
    env = make(failure_penalty=7.0, fidelity=fidelity)
    env.reset(seed=0)
    solver = env.solver

    def boom(*a, **k):
        raise ConvergenceError(1, 0.0, solver.state, 1.0)

    monkeypatch.setattr(solver, "advance", boom)
    obs, r, term, trunc, info = env.step(np.zeros(3, dtype=np.float32))
    assert term and not trunc and r == -7.0 and info["solver_failed"]
    assert env.observation_space.contains(obs)
    monkeypatch.undo()
    obs, info = env.reset(seed=1)
    assert not info["solver_failed"]
    assert not env.step(np.zeros(3, dtype=np.float32))[2]


def test_spin_up_failure_does_not_raise():
    env = make(config={**FAST["config"], "max_newton_iterations": 1}, fidelity="reference")
    with pytest.warns(UserWarning, match="spin-up"):
        obs, info = env.reset(seed=0)
    assert info["solver_failed"]
    _, r, term, _, _ = env.step(np.zeros(3, dtype=np.float32))
    assert term and r < 0


def test_thrust_demand_changes_during_an_episode():
    env = make(task="thrust_tracking", demand_segment_steps=(2, 3))
    env.reset(seed=4)
    demands = []
    for _ in range(8):
        _, _, _, _, info = env.step(np.zeros(3, dtype=np.float32))
        demands.append(info["thrust_demand_n"])
    assert np.ptp(demands) > 0.05 * env.thrust_reference_n
    lo, hi = env.task.thrust_demand_range
    assert all(
        lo * env.thrust_reference_n - 1e-12 <= d <= hi * env.thrust_reference_n + 1e-12 for d in demands
    )


def test_flow_speed_randomisation_is_observed():
    env = make(flow_speed_range=(0.25, 0.4))
    speeds = {round(float(env.reset(seed=s)[1]["flow_speed_m_s"]), 6) for s in range(3)}
    assert len(speeds) == 3 and all(0.25 <= u <= 0.4 for u in speeds)


def test_rgb_array_render():
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.zeros(3, dtype=np.float32))
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.std() > 0
    assert env.metadata["render_fps"] >= 1


@pytest.mark.parametrize("fidelity", ["fast", "reference"])
def test_memory_stays_flat(fidelity):
    env = make(frequency_range_hz=(12.0, 13.0), fidelity=fidelity)  # short cycles: many steps quickly
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.zeros(3, dtype=np.float32))
    tracemalloc.start()
    base, _ = tracemalloc.get_traced_memory()
    for _ in range(25):
        env.step(np.zeros(3, dtype=np.float32))
    now, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert now - base < 200_000  # bytes: the wake ring buffer has a fixed size


@pytest.mark.parametrize("fidelity", ["fast", "reference"])
def test_switching_the_load_does_not_create_energy(fidelity):
    """1e8 -> 1e2 Ohm at full amplitude: the harvest reported is bounded by what R = 1e2 gives in a
    steady cycle plus the capacitor's stored energy (the trapezoidal circuit rings when dt >> R C_p)."""
    env = make(spin_up_cycles=3.0, fidelity=fidelity)
    hi = env.command_to_action(12.0, 12.0, 1e8)
    lo = env.command_to_action(12.0, 12.0, 1e2)
    env.reset(seed=0, options={"initial_action": hi})
    _, _, _, _, info_hi = env.step(hi)
    _, _, _, _, info_switch = env.step(lo)
    _, _, _, _, info_lo = env.step(lo)
    stored = 0.5 * env.config.capacitance_f * (info_hi["voltage_rms_v"] * math.sqrt(2)) ** 2
    bound = info_lo["harvested_power_w"] * 1.5 + stored / (1 / 12.0)
    assert info_switch["harvested_power_w"] < bound
    assert info_switch["harvested_power_w"] < 1e-2  # watts: not the 24 W the nodal voltage would give


def test_fast_fidelity_passes_the_checkers_and_matches_the_reference_at_small_amplitude():
    """fidelity="fast" (the default, docs/fast.md): same API; exact to first order, so at 2 deg it
    agrees with the reference UVLM to a few percent."""
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    sb3_check_env(make(fidelity="fast"), warn=True)
    infos = {}
    for fid in ("fast", "reference"):
        env = make(fidelity=fid, amplitude_range_deg=(1.0, 3.0), spin_up_cycles=4.0)
        a = env.command_to_action(2.0, 4.0, 5e4)
        env.reset(seed=0, options={"initial_action": a})
        for _ in range(2):
            _, _, term, _, infos[fid] = env.step(a)
        assert not term
    for key in ("thrust_n", "harvested_power_w", "input_power_w", "tip_amplitude_ratio", "voltage_rms_v"):
        assert infos["fast"][key] == pytest.approx(infos["reference"][key], rel=0.03), key
