"""The accurate fidelity: the reference's nonlinear UVLM in one numba call per control interval
(docs/accurate.md). The kernel is checked against the reference solver it ports (exactly, when it
rebuilds the lattice at the converged iterate), and its one-lattice-per-step scheme against the
medium fidelity, whose numerical settings it shares."""

import math

import numpy as np
import pytest

import piezotail_env as pt
from piezotail_env.kinematics import HarmonicPitch
from piezotail_env.solvers import ConvergenceError, Solver, SolverError, make_solver
from piezotail_env.solvers.accurate import AccurateSolver
from piezotail_env.solvers.reference import CoupledSolver

FIELDS = ("thrust", "lateral_force", "input_power", "fluid_power", "root_torque", "voltage")


def _pitch(cfg, k, amp_deg, n_steps, ramp_periods=1.0):
    f = cfg.frequency_hz(k)
    dt = pt.default_time_step(cfg, f)
    t = np.arange(n_steps + 1) * dt
    return f, dt, HarmonicPitch(math.radians(amp_deg), f, ramp_time_s=ramp_periods / f).evaluate(t)


def _max_rel(a, b, name):
    x, y = getattr(a, name), getattr(b, name)
    return float(np.abs(x - y).max() / max(np.abs(y).max(), 1e-300))


def test_rigid_plate_loads_equal_the_reference_to_round_off():
    """No beam: the kernel's lattice, circulation, wake and loads are the reference's, step by step."""
    cfg = pt.TailConfig(rigid=True)
    _, dt, (th, thd, thdd) = _pitch(cfg, 4.0, 8.0, 60)
    a = AccurateSolver(cfg, 2e4, dt, far_wake_coarsening=0.0)
    a.far_wake_single_precision = False  # the port in the reference's own precision
    r = CoupledSolver(cfg, 2e4, dt, fluid="uvlm")
    a.reset(thdd[0])
    r.reset(thdd[0])
    ta, tr = a.advance(th[1:], thd[1:], thdd[1:]), r.advance(th[1:], thd[1:], thdd[1:])
    for name in FIELDS[:5]:
        assert _max_rel(ta, tr, name) < 1e-12, name
    np.testing.assert_allclose(ta.max_wake_circulation, tr.max_wake_circulation, rtol=1e-12)


def test_kernel_reproduces_the_strongly_coupled_reference_when_it_rebuilds_the_lattice():
    """Unimorph, 8 deg, k = 4, 40 steps from rest; three lattices per step and a tight tolerance:
    the kernel converges to the reference's coupled solution (measured 7e-6: the far wake is frozen at
    another iterate than the reference's)."""
    cfg = pt.TailConfig()
    _, dt, (th, thd, thdd) = _pitch(cfg, 4.0, 8.0, 40)
    a = AccurateSolver(cfg, 2e4, dt, far_wake_coarsening=0.0, tolerance=1e-10)
    a.geometry_passes, a.refresh_far_wake, a.far_wake_single_precision = 3, True, False
    r = CoupledSolver(cfg.replace(newton_tolerance=1e-10), 2e4, dt, fluid="uvlm")
    a.reset(thdd[0])
    r.reset(thdd[0])
    ta, tr = a.advance(th[1:], thd[1:], thdd[1:]), r.advance(th[1:], thd[1:], thdd[1:])
    for name in FIELDS:
        assert _max_rel(ta, tr, name) < 3e-5, name
    assert _max_rel(ta, tr, "q") < 3e-5


def _last_cycle_means(solver, cfg, k, amp, cycles=5):
    f = cfg.frequency_hz(k)
    dt = pt.default_time_step(cfg, f)
    n = int(round(cycles / (f * dt)))
    th, thd, thdd = HarmonicPitch(math.radians(amp), f, ramp_time_s=2.0 / f).evaluate(np.arange(n + 1) * dt)
    solver.reset(thdd[0])
    tr = solver.advance(th[1:], thd[1:], thdd[1:])
    last = slice(-int(round(1.0 / (f * dt))), None)
    return np.array([tr.thrust[last].mean(), tr.input_power[last].mean(), np.ptp(tr.voltage[last]),
                     np.ptp(tr.q[last, -2])]), tr  # fmt: skip


@pytest.mark.parametrize("piezo,k", [(True, 6.0), (False, 4.0)])
def test_one_lattice_per_step_agrees_with_the_medium_fidelity(piezo, k):
    """Near the in-water resonances at 8 deg (where the linear model is off by 100-400 %): mean
    thrust, input power, voltage and tip excursion of the last cycle within 1 % of the medium
    fidelity (measured 0.02-0.2 %), with about two load evaluations per step."""
    cfg = pt.TailConfig(piezo=piezo)
    dt = pt.default_time_step(cfg, cfg.frequency_hz(k))
    acc, tr = _last_cycle_means(make_solver("accurate", cfg, dt, 2e4), cfg, k, 8.0)
    med, _ = _last_cycle_means(make_solver("medium", cfg, dt, 2e4), cfg, k, 8.0)
    keep = [0, 1, 3] + ([2] if piezo else [])
    np.testing.assert_allclose(acc[keep], med[keep], rtol=1e-2)
    assert tr.newton_iterations.mean() < 2.5


def test_an_acceleration_predictor_breaks_the_one_lattice_step_only_without_numerical_damping():
    """Why the lattice is built at a velocity-extrapolated predictor: the trapezoidal rule's
    (rho_infinity = 1) accelerations carry an undamped (-1)^n component, and a lattice frozen at
    the acceleration predictor q_hat + dt^2/4 a^n puts it into the loads (mean thrust 22 % low at
    k = 6, measured). Generalized-alpha damps that component, and the two predictors then agree."""
    for rho_inf in (1.0, pt.DEFAULT_RHO_INFINITY):
        cfg = pt.TailConfig(rho_infinity=rho_inf)
        dt = pt.default_time_step(cfg, cfg.frequency_hz(6.0))
        good, _ = _last_cycle_means(AccurateSolver(cfg, 2e4, dt), cfg, 6.0, 8.0)
        bad_solver = AccurateSolver(cfg, 2e4, dt)
        bad_solver.extrapolation = 0.0
        if rho_inf == 1.0:
            try:
                bad, _ = _last_cycle_means(bad_solver, cfg, 6.0, 8.0)
            except SolverError:
                continue  # it may also fail outright
            assert abs(bad[0] - good[0]) > 0.1 * abs(good[0])
        else:
            bad, _ = _last_cycle_means(bad_solver, cfg, 6.0, 8.0)
            assert abs(bad[0] - good[0]) < 0.01 * abs(good[0])


def test_accurate_solver_implements_the_protocol_and_validates_its_options():
    cfg = pt.TailConfig()
    dt = pt.default_time_step(cfg, 6.0)
    s = make_solver("accurate", cfg, dt, 2e4)
    assert isinstance(s, Solver)
    with pytest.raises(RuntimeError):
        s.advance(np.zeros(1), np.zeros(1), np.zeros(1))
    rec = s.reset(0.0)
    assert len(rec) == 1 and rec.q.shape == (1, s.n_dof)
    tr = s.advance(np.full(3, 0.01), np.full(3, 0.5), np.zeros(3))
    assert len(tr) == 3 and s.state.t == pytest.approx(3 * dt)
    gam, lines = s.wake_snapshot()
    assert gam.shape == (3, cfg.n_spanwise) and lines.shape == (4, cfg.n_spanwise + 1, 3)
    s.set_load_resistance(1e6)
    assert s.load_resistance_ohm == 1e6
    for kwargs, name in (({"far_wake_coarsening": 2.0}, "far_wake_coarsening"),
                         ({"tolerance": 0.0}, "tolerance"),
                         ({"uvlm_options": {"wake": "free"}}, "wake")):  # fmt: skip
        with pytest.raises(ValueError, match=name):
            AccurateSolver(cfg, 2e4, dt, **kwargs)
    with pytest.raises(ValueError, match="fluid"):
        make_solver("accurate", cfg, dt, 2e4, fluid="none")


def test_iteration_cap_raises_the_reference_error_type():
    cfg = pt.TailConfig(max_newton_iterations=1)
    _, dt, (th, thd, thdd) = _pitch(cfg, 6.0, 8.0, 20)
    s = AccurateSolver(cfg, 2e4, dt)
    s.reset(thdd[0])
    with pytest.raises(ConvergenceError):
        s.advance(th[1:], thd[1:], thdd[1:])


def test_env_runs_on_the_accurate_fidelity():
    import gymnasium as gym

    env = gym.make("PiezoTail-v0", fidelity="accurate", config={"n_chordwise": 4, "n_spanwise": 4,
                   "n_elements": 4}, steps_per_cycle=16, spin_up_cycles=0.5)  # fmt: skip
    env.reset(seed=0)
    _, reward, term, _, info = env.step(env.action_space.sample())
    assert not term and math.isfinite(reward) and not info["solver_failed"]


def test_variable_time_step_keeps_the_cycle_means():
    """Blocks of 48 and 96 steps per period (variable-step BDF2, the shed line at shed_offset U dt
    of each step, the wake's rows for its length) end within 2 % of a constant 64 steps per
    period (measured 1.1 % on thrust, 0.5 % on input power and voltage)."""
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(6.0)
    period = 1.0 / f
    motion = HarmonicPitch(math.radians(8.0), f, ramp_time_s=2.0 * period)

    def run(blocks):
        s = AccurateSolver(cfg, 2e4, period / blocks[0][0], min_time_step=period / max(n for n, _ in blocks))
        s.reset(0.0)
        t = 0.0
        for n, cycles in blocks:
            s.set_time_step(period / n)
            times = t + np.arange(1, n * cycles + 1) * (period / n)
            tr = s.advance(*motion.evaluate(times))
            t = times[-1]
        last = slice(-blocks[-1][0], None)
        return np.array([tr.thrust[last].mean(), tr.input_power[last].mean(), np.ptp(tr.voltage[last])])

    steady = run([(64, 8)])
    mixed = run([(48, 1), (96, 1), (48, 1), (96, 1), (64, 2), (48, 1), (64, 1)])
    np.testing.assert_allclose(mixed, steady, rtol=2e-2)
    s = AccurateSolver(cfg, 2e4, 1e-3, min_time_step=5e-4)
    with pytest.raises(ValueError, match="min_time_step"):
        s.set_time_step(1e-4)


def test_env_gives_every_cycle_the_same_number_of_steps_on_the_accurate_fidelity():
    from piezotail_env.env import PiezoTailEnv

    env = PiezoTailEnv(fidelity="accurate", config={"n_chordwise": 4, "n_spanwise": 4, "n_elements": 4},
                       steps_per_cycle=16, spin_up_cycles=1.0)  # fmt: skip
    cfg = env.base_config
    # 16 steps per cycle up to k = 7 (8.2 Hz), in proportion to k above it: 26 at 13 Hz (k = 11.1)
    assert env.cycle_steps(cfg, 2.0) == 16 and env.cycle_steps(cfg, cfg.frequency_hz(7.0)) == 16
    assert env.cycle_steps(cfg, 13.0) == math.ceil(16 * cfg.reduced_frequency(13.0) / 7.0) == 26
    env.reset(seed=0, options={"initial_action": np.array([0.0, -1.0, 0.0])})  # 2 Hz
    assert env.solver.dt == pytest.approx(1.0 / (2.0 * 16), rel=1e-9)
    assert env.solver.min_time_step == pytest.approx(1.0 / (13.0 * 26), rel=1e-12)
    env.step(np.array([0.0, 1.0, 0.0], dtype=np.float32))  # 13 Hz, reached over half a cycle
    assert 1.0 / (13.0 * 26) < env.solver.dt < 1.0 / (2.0 * 16)
    env.step(np.array([0.0, 1.0, 0.0], dtype=np.float32))
    assert env.solver.dt == pytest.approx(1.0 / (13.0 * 26), rel=1e-6)
    fixed = PiezoTailEnv(fidelity="accurate", config=cfg, steps_per_cycle=16,
                         step_knee_reduced_frequency=100.0)  # fmt: skip
    assert fixed.cycle_steps(cfg, 13.0) == 16
    with pytest.raises(ValueError, match="step_knee_reduced_frequency"):
        PiezoTailEnv(fidelity="accurate", step_knee_reduced_frequency=0.0)


# Agreement with the reference (prescribed wake, its default dt; 8 cycles, the last 2 averaged):
# harvest, voltage amplitude and A/A_inf within 5 %, mean thrust and input power within 10 %
# (issue targets; measured worst cases in docs/accurate.md).
TARGETS = {"harvested_power_w": 0.05, "voltage_amplitude_v": 0.05, "tip_amplitude_ratio": 0.05,
           "thrust_n": 0.10, "input_power_w": 0.10}  # fmt: skip


def _action_range_grid():
    cfg = pt.TailConfig()
    cases = [
        (amp, f, cfg.optimal_resistance_ohm(f))
        for amp in (2.0, 5.0, 8.0, 12.0)
        for f in (3.0, 6.0, 9.0, 13.0)
    ]
    cases += [(12.0, f, r) for f in (6.0, 13.0) for r in (1e2, 1e6, 1e8)]
    return cases


def _check_against_reference(amp, f, r, piezo=True):
    """The accurate fidelity at the reference's time step and at the environment's
    (:func:`piezotail_env.steps_per_cycle`) against the reference, within the targets."""
    cfg = pt.TailConfig(piezo=piezo)
    kw = dict(cycles=8, average_cycles=2, ramp_cycles=2.0, fluid="uvlm")
    ref = pt.simulate(cfg, f, amp, r, fidelity="reference", **kw).summary()
    for dt in (None, 1.0 / (f * pt.steps_per_cycle(cfg, f))):
        acc = pt.simulate(cfg, f, amp, r, fidelity="accurate", dt=dt, **kw).summary()
        for name, tol in TARGETS.items():
            if piezo or name not in ("harvested_power_w", "voltage_amplitude_v"):
                assert acc[name] == pytest.approx(ref[name], rel=tol), (name, dt)


def test_worst_case_of_the_action_range_meets_the_targets_against_the_reference():
    """12 deg, 9 Hz, R_opt: the largest errors of the grid (harvest +2.2 % at the reference's
    step, +4.4 % at the environment's)."""
    _check_against_reference(12.0, 9.0, pt.TailConfig().optimal_resistance_ohm(9.0))


def test_bare_tail_input_power_at_the_highest_frequency_meets_the_target_at_the_env_step():
    """Bare tail, k = 11, 8 deg: the worst input power of the agreement matrix (-5.7 % at the
    reference's step; at the environment's 77 steps per cycle -8.0 %; a fixed 48 gave -12.9 %)."""
    cfg = pt.TailConfig(piezo=False)
    _check_against_reference(8.0, cfg.frequency_hz(11.0), 2e4, piezo=False)


@pytest.mark.slow
@pytest.mark.parametrize("amp,f,r", _action_range_grid())
def test_action_range_meets_the_targets_against_the_reference(amp, f, r):
    _check_against_reference(amp, f, r)


def _env_step_cycle_means(piezo, k, amp, **settings):
    """Last-cycle means at the environment's 48 steps per cycle (8 cycles), with solver settings."""
    cfg = pt.TailConfig(piezo=piezo)
    f = cfg.frequency_hz(k)
    dt = 1.0 / (48 * f)
    n = 8 * 48
    th, thd, thdd = HarmonicPitch(math.radians(amp), f, ramp_time_s=2.0 / f).evaluate(np.arange(n + 1) * dt)
    s = AccurateSolver(cfg, 2e4, dt)
    for name, value in settings.items():
        setattr(s, name, value)
    s.reset(thdd[0])
    tr = s.advance(th[1:], thd[1:], thdd[1:])
    means = [tr.thrust[-48:].mean(), tr.input_power[-48:].mean(), np.ptp(tr.q[-48:, -2])]
    return np.array(means + ([np.ptp(tr.voltage[-48:])] if piezo else []))


@pytest.mark.parametrize("piezo,k,amp", [(True, 2.0, 8.0), (True, 6.0, 8.0), (False, 11.0, 8.0)])
def test_far_wake_sampled_every_other_step_keeps_the_cycle_means(piezo, k, amp):
    """The wake groups beyond 0.1 chords behind the last collocation point, evaluated every second
    step and extrapolated quadratically in time in between: the last cycle's means within 0.5 % of
    evaluating them at every step (measured <= 0.34 % at the environment's 48 steps per cycle)."""
    every_step = _env_step_cycle_means(piezo, k, amp, slow_wake_every=1, bound_every=1)
    sampled = _env_step_cycle_means(piezo, k, amp, slow_wake_every=2, bound_every=1)
    np.testing.assert_allclose(sampled, every_step, rtol=5e-3)


@pytest.mark.parametrize("piezo,k,amp", [(True, 6.0, 8.0), (False, 11.0, 8.0), (True, 8.0, 12.0)])
def test_bound_induction_sampled_every_other_step_keeps_the_cycle_means(piezo, k, amp):
    """The bound lattice's induction at its legs depends only on the deflection in the body frame:
    sampled every second step and extrapolated quadratically in time, it moves the last cycle's
    means by < 0.5 % (measured <= 0.12 %) against evaluating it at every step."""
    every_step = _env_step_cycle_means(piezo, k, amp, slow_wake_every=1, bound_every=1)
    sampled = _env_step_cycle_means(piezo, k, amp, slow_wake_every=1, bound_every=2)
    np.testing.assert_allclose(sampled, every_step, rtol=5e-3)


@pytest.mark.parametrize("piezo,k,amp", [(True, 6.0, 8.0), (False, 11.0, 8.0), (True, 11.0, 12.0)])
def test_far_wake_in_single_precision_keeps_the_cycle_means(piezo, k, amp):
    """The far wake's velocity at the body in float32 (its round-off ~1e-6 of that velocity at the
    body's distance from it): the last cycle's means within 1e-6 relative of float64 (measured
    <= 1.2e-7)."""
    double = _env_step_cycle_means(piezo, k, amp, far_wake_single_precision=False)
    single = _env_step_cycle_means(piezo, k, amp, far_wake_single_precision=True)
    np.testing.assert_allclose(single, double, rtol=1e-6)
    assert not np.array_equal(single, double)  # the option does switch the precision


def test_lattice_rebuilds_work_with_the_two_rate_far_wake():
    """geometry_passes > 1 with refresh_far_wake re-evaluates the sampled far wake at the converged
    lattice without corrupting its sample history (it once sampled twice at the same time and
    divided by zero at step 11); the default sampling then agrees with every group at every step."""
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(4.0)
    thrust = []
    for slow_every in (2, 1):
        s = AccurateSolver(cfg, 2e4, pt.default_time_step(cfg, f))
        s.geometry_passes, s.refresh_far_wake, s.slow_wake_every = 3, True, slow_every
        means, _ = _last_cycle_means(s, cfg, 4.0, 8.0)
        thrust.append(means[0])
    assert np.isfinite(thrust).all()
    assert thrust[0] == pytest.approx(thrust[1], rel=5e-3)


def test_a_reset_solver_repeats_a_fresh_one_whatever_step_it_ran_before():
    """The first step after reset() starts the BDF2 history at its own step (it once used the step
    of the run before the reset, and the environment's episodes were not reproducible)."""
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(6.0)
    dt = 1.0 / (48 * f)
    th, thd, thdd = HarmonicPitch(math.radians(8.0), f, ramp_time_s=1.0 / f).evaluate(dt * np.arange(97))
    fresh = AccurateSolver(cfg, 2e4, dt, min_time_step=dt / 2)
    fresh.reset(thdd[0])
    want = fresh.advance(th[1:], thd[1:], thdd[1:])
    used = AccurateSolver(cfg, 2e4, dt, min_time_step=dt / 2)
    used.set_time_step(dt / 2)
    used.reset(0.0)
    used.advance(*HarmonicPitch(0.1, 2 * f).evaluate(dt / 2 * np.arange(1, 30)))
    used.reset(thdd[0])
    used.set_time_step(dt)
    got = used.advance(th[1:], thd[1:], thdd[1:])
    for name in ("q", "voltage", "thrust", "input_power"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
