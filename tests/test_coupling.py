"""Strongly coupled FSI (eqs. 41-51): fluid Jacobian, Newton convergence, energy budget."""

import math

import numpy as np
import pytest

import piezotail_env as pt
from piezotail_env.fluid.uvlm import UVLMSolver
from piezotail_env.fluid.uvlm.jacobian import FluidJacobian
from piezotail_env.kinematics import HarmonicPitch
from piezotail_env.solvers.reference import ConvergenceError, CoupledSolver


def _advanced_solver(cfg, f=6.7, steps=30):
    dt = pt.default_time_step(cfg, f)
    s = UVLMSolver(cfg, dt, reuse_wake_velocity=True)
    rng = np.random.default_rng(3)
    n = s.n_dof
    for i in range(1, steps + 1):
        t = i * dt
        th = 0.14 * math.sin(2 * math.pi * f * t)
        thd = 0.14 * 2 * math.pi * f * math.cos(2 * math.pi * f * t)
        s.solve(th, thd, 2e-3 * math.sin(40 * t) * np.ones(n), 0.08 * math.cos(40 * t) * np.ones(n))
        s.advance()
    t = (steps + 1) * dt
    state = (0.14 * math.sin(2 * math.pi * f * t), 0.3, 2e-3 * rng.normal(size=n), 0.1 * rng.normal(size=n))
    return s, state


@pytest.mark.parametrize("piezo", [True, False])
def test_fluid_jacobian_is_the_exact_derivative_at_fixed_geometry(piezo):
    """At fixed geometry and wake the loads are quadratic in q_t: central differences are exact."""
    s, (th, thd, q, qd) = _advanced_solver(pt.TailConfig(piezo=piezo))
    s.solve(th, thd, q, qd)
    jac = FluidJacobian(s).matrix()
    n = s.n_dof
    fd = np.zeros((n, n))
    h = 1e-2
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        fp = s.solve(th, thd, q, qd + e).generalized_force
        fm = s.solve(th, thd, q, qd - e).generalized_force
        fd[:, k] = (fp - fm) / (2 * h)
    np.testing.assert_allclose(jac, fd, atol=1e-9 * np.max(np.abs(fd)))
    # the added mass dominates: J is large and negative on the deflection DOFs
    assert np.all(np.diag(jac)[0::2] < 0)


@pytest.mark.parametrize(
    ("piezo", "f", "r"), [(True, 2.0, 1e2), (True, 6.7, 2e4), (False, 13.0, 2e4), (True, 13.0, 1e8)]
)
def test_newton_converges_in_few_iterations(piezo, f, r):
    res = pt.simulate(pt.TailConfig(piezo=piezo), f, 8.0, r, cycles=3, fluid="uvlm")
    it = res.newton_iterations[1:]
    assert it.mean() <= 5.0
    assert it.max() <= 10
    assert np.all(np.isfinite(res.q))


@pytest.mark.parametrize(("piezo", "f", "r"), [(True, 2.0, 1.24e5), (False, 4.0, 2e4)])
def test_energy_budget_root_equals_fluid_plus_electrical(piezo, f, r):
    """mean(root torque * theta_t) = mean fluid power + mean V^2/R over steady cycles (< 1 %)."""
    s = pt.simulate(pt.TailConfig(piezo=piezo), f, 8.0, r, cycles=6, fluid="uvlm").summary()
    assert abs(s["energy_balance_residual"]) < 1e-2
    assert s["root_power_w"] == pytest.approx(s["fluid_power_w"] + s["harvested_power_w"], rel=1e-2)
    assert s["fluid_power_w"] > 0 and s["input_power_w"] > 0


def test_rigid_tail_coupled_equals_the_uvlm_alone():
    cfg = pt.TailConfig(rigid=True)
    f = 4.0
    res = pt.simulate(cfg, f, 8.0, 2e4, cycles=2, ramp_cycles=0.0, fluid="uvlm")
    dt = res.dt
    uv = UVLMSolver(cfg, dt)
    m = HarmonicPitch(math.radians(8.0), f)
    thrust = [0.0]
    for i in range(1, len(res.t)):
        th, thd, _ = m.evaluate(res.t[i])
        thrust.append(uv.step(float(th), float(thd)).thrust_n)
    np.testing.assert_allclose(res.thrust, thrust, rtol=1e-10, atol=1e-12)
    assert res.summary()["tip_amplitude_ratio"] == pytest.approx(1.0, rel=1e-3)


def test_non_convergence_raises_with_the_step_and_state():
    cfg = pt.TailConfig(max_newton_iterations=1)
    with pytest.raises(ConvergenceError) as exc:
        pt.simulate(cfg, 6.7, 8.0, 2e4, cycles=2, fluid="uvlm")
    err = exc.value
    assert err.step_index >= 1 and err.state.q.shape == (16,) and err.residual > cfg.newton_tolerance
    assert "did not converge" in str(err)


def test_load_resistance_can_change_between_steps():
    cfg = pt.TailConfig()
    sol = CoupledSolver(cfg, 1e3, 1e-3, fluid="none")
    sol.reset()
    sol.step(0.0, 0.1, 10.0)
    sol.set_load_resistance(1e6)
    assert sol.load_resistance_ohm == 1e6
    rec = sol.step(0.0001, 0.1, 10.0)
    assert math.isfinite(rec.state.voltage)
    with pytest.raises(ValueError, match="load_resistance_ohm"):
        sol.set_load_resistance(-1.0)


def test_coupled_solver_rejects_unknown_models():
    with pytest.raises(ValueError, match="fluid"):
        CoupledSolver(pt.TailConfig(), 1e3, 1e-3, fluid="cfd")
    with pytest.raises(ValueError, match="wake"):
        CoupledSolver(pt.TailConfig(), 1e3, 1e-3, fluid="uvlm", wake="frozen")


@pytest.mark.slow
@pytest.mark.parametrize("piezo", [True, False])
@pytest.mark.parametrize("f", [2.0, 4.0, 6.7, 9.0, 13.0])
@pytest.mark.parametrize("r", [1e2, 1e4, 1e6, 1e8])
def test_newton_target_over_the_whole_study(piezo, f, r):
    """The issue's target: <= 5 iterations per step on average at 1e-8, 2-13 Hz, 1e2-1e8 Ohm."""
    if not piezo and r != 1e2:
        pytest.skip("the bare beam has no circuit")
    res = pt.simulate(pt.TailConfig(piezo=piezo), f, 8.0, r, cycles=4, fluid="uvlm")
    assert res.newton_iterations[1:].mean() <= 5.0


def _coupled_run(cfg, f, cycles, steps_per_period, **loop):
    """(signals (steps, 3): V, thrust, tip q; mean Newton iterations; far-wake evaluations) of a
    coupled run with the Newton loop's settings ``loop`` (CoupledSolver attributes)."""
    dt = 1.0 / (f * steps_per_period)
    n = cycles * steps_per_period
    motion = HarmonicPitch(math.radians(8.0), f, ramp_time_s=1.0 / f)
    th, thd, thdd = motion.evaluate(np.arange(n + 1) * dt)
    s = CoupledSolver(cfg, 2e4, dt, fluid="uvlm")
    for key, value in loop.items():
        setattr(s, key, value)
    s.reset(thdd[0])
    recs = [s.step(th[i], thd[i], thdd[i]) for i in range(1, n + 1)]
    signals = np.array([[r.state.voltage, r.thrust_n, r.state.q[-2]] for r in recs])
    assert s.uvlm is not None
    return signals, np.mean([r.newton_iterations for r in recs]), s.uvlm.far_wake_evaluations


#: the Newton loop before its cheaper first iterate: constant-acceleration predictor, the far wake
#: refreshed at every step, the fluid Jacobian rebuilt at every step
PLAIN_LOOP = {"predictor": "constant_acceleration", "accept_predictor_wake": False, "jacobian_interval": 1}


def test_the_cheaper_first_iterate_changes_the_path_not_the_converged_step():
    """The linear-acceleration predictor, the predictor's far wake taken as refreshed when its
    residual is within the refresh tolerance, and a lagged Jacobian: fewer solves and far-wake
    evaluations, the same step to the refresh tolerance (docs/model.md, section 8)."""
    cfg, f = pt.TailConfig(), pt.TailConfig().frequency_hz(6.0)
    plain, it_plain, far_plain = _coupled_run(cfg, f, 2, 96, **PLAIN_LOOP)
    new, it_new, far_new = _coupled_run(cfg, f, 2, 96)
    scale = np.abs(plain).max(axis=0)
    assert np.all(np.abs(new - plain).max(axis=0) <= 2e-4 * scale)
    last = slice(96, None)  # the second cycle's means
    assert np.all(np.abs(new[last].mean(axis=0) - plain[last].mean(axis=0)) <= 2e-5 * scale)
    np.testing.assert_allclose((new[last, 0] ** 2).mean(), (plain[last, 0] ** 2).mean(), rtol=2e-5)
    assert it_new < 0.85 * it_plain
    assert far_new < 0.7 * far_plain


@pytest.mark.parametrize("predictor", ["linear_acceleration", "constant_acceleration"])
def test_either_predictor_converges_to_the_same_step(predictor):
    """The predictor only starts the iteration: with the far wake refreshed at every step the
    converged steps agree to the Newton tolerance's scale."""
    cfg, f = pt.TailConfig(), pt.TailConfig().frequency_hz(6.0)
    ref, _, _ = _coupled_run(cfg, f, 1, 96, **PLAIN_LOOP)
    out, _, _ = _coupled_run(cfg, f, 1, 96, **{**PLAIN_LOOP, "predictor": predictor})
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-6 * float(np.abs(ref).max()))


def test_a_jacobian_never_rebuilt_on_schedule_is_rebuilt_when_the_loop_slows():
    """jacobian_interval so large that only the slow-convergence rebuild renews the Jacobian: every
    step still converges, to the step of the every-step Jacobian."""
    cfg, f = pt.TailConfig(), pt.TailConfig().frequency_hz(6.0)
    ref, _, _ = _coupled_run(cfg, f, 1, 96, jacobian_interval=1)
    out, _, _ = _coupled_run(cfg, f, 1, 96, jacobian_interval=10**9)
    scale = np.abs(ref).max(axis=0)
    assert np.all(np.abs(out - ref).max(axis=0) <= 2e-4 * scale)


def test_an_unknown_predictor_is_refused_with_its_name():
    s = CoupledSolver(pt.TailConfig(), 2e4, 1e-3, fluid="uvlm")
    s.predictor = "quadratic"
    s.reset()
    with pytest.raises(ValueError, match="predictor must be one of"):
        s.step(0.01, 0.1, 0.0)
