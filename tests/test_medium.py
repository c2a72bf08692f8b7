"""MEDIUM fidelity (docs/medium.md): the reference UVLM with a coarsened far wake and a looser
Newton tolerance. The coarsening is checked against the exact wake it replaces, the whole model
against the reference."""

import math

import numpy as np
import pytest

import piezotail_env as pt
from piezotail_env.fluid.uvlm import UVLMSolver
from piezotail_env.fluid.uvlm.kernels import induced_velocity
from piezotail_env.fluid.uvlm.wake_models import CoarsenedWakeInfluence, ExactWakeInfluence
from piezotail_env.solvers.medium import (
    DEFAULT_FAR_WAKE_COARSENING,
    MEDIUM_JACOBIAN_INTERVAL,
    MEDIUM_NEWTON_TOLERANCE,
    medium_solver,
)

CFG = pt.TailConfig()


def _wavy_wake_solver(coarsening=0.0, k=6.0, steps=None):
    """A solver whose stored wake is the displaced, wavy wake of 8-degree pitching (buffer full)."""
    f = CFG.frequency_hz(k)
    dt = pt.default_time_step(CFG, f)
    s = UVLMSolver(CFG, dt, far_wake_coarsening=coarsening)
    n = s.n_dof
    steps = steps or s.wake_capacity + 5
    amp = math.radians(8.0)
    for i in range(1, steps + 1):
        w = 2 * math.pi * f * i * dt
        s.solve(amp * math.sin(w), amp * 2 * math.pi * f * math.cos(w), 4e-3 * math.sin(w - 1.0) * np.ones(n),
                4e-3 * 2 * math.pi * f * math.cos(w - 1.0) * np.ones(n))  # fmt: skip
        s.advance()
    return s


def _influence(s, coarsening):
    row, offset = s.speed * s.dt, s.stations.x_vert[s.nx] - s.stations.x_col[s.nx - 1]
    return CoarsenedWakeInfluence(coarsening, row, offset) if coarsening > 0 else ExactWakeInfluence()


def _far_velocity(s, coarsening):
    """Far-wake velocity at the collocation points of the undeformed lattice, with the given
    coarsening applied to the solver's stored wake."""
    influence = _influence(s, coarsening)
    geom = s.prepare(0.1)
    _, far = influence.segments(s.wake, geom.verts[s.nx])
    out = np.zeros((s.n_panels, 3))
    induced_velocity(geom.colloc, np.ascontiguousarray(far), s.core_radius_squared, out)
    return out


def test_coarsening_groups_are_geometric_and_start_with_the_newest_ring():
    s = _wavy_wake_solver(0.1, steps=60)
    st = s.wake_influence.groups(s.wake_capacity)
    assert st[0] == 0 and st[1] == 1 and st[-1] == s.wake_capacity
    sizes = np.diff(st)
    row, offset = s.speed * s.dt, s.stations.x_vert[s.nx] - s.stations.x_col[s.nx - 1]
    dist = offset + st[:-1] * row
    assert np.all(sizes <= np.maximum(1, np.floor(0.1 * dist / row)) + (np.arange(len(sizes)) == 0))
    assert 30 < len(sizes) < 80  # a few tens of groups instead of hundreds of rings
    assert np.all(sizes[1:-1] >= 1)


def test_single_ring_groups_reproduce_the_exact_far_wake():
    """With every group one ring the coarsened far wake is the exact one (up to round-off)."""
    s = _wavy_wake_solver()
    exact = _far_velocity(s, 0.0)
    tiny = _far_velocity(s, 1e-9)
    assert np.abs(tiny - exact).max() <= 1e-12 * np.abs(exact).max()


def test_coarsening_error_falls_as_its_square_and_keeps_the_total_circulation():
    s = _wavy_wake_solver()
    exact = _far_velocity(s, 0.0)
    err = {a: np.abs(_far_velocity(s, a) - exact).max() / np.abs(exact).max() for a in (0.05, 0.1, 0.2)}
    assert err[0.1] < 0.04  # of the far wake's own velocity; ~1 % on the loads (docs/medium.md)
    assert 2.5 < err[0.2] / err[0.1] < 8.0 and 2.5 < err[0.1] / err[0.05] < 8.0  # ~ coarsening^2
    # the amalgamation keeps each group's doublet integral: the summed ring circulation
    influence = _influence(s, 0.2)
    st = influence.groups(s.wake.count)
    influence.segments(s.wake, s.prepare(0.0).verts[s.nx])
    gbar = influence._gbar[: len(st) - 1]
    assert (gbar * np.diff(st)[:, None]).sum() == pytest.approx(s.wake.ordered_gamma().sum(), rel=1e-12)


def test_coarsening_is_validated():
    with pytest.raises(ValueError, match="far_wake_coarsening"):
        UVLMSolver(CFG, 1e-3, far_wake_coarsening=1.5)
    with pytest.raises(ValueError, match="far_wake_coarsening"):
        UVLMSolver(CFG, 1e-3, wake="free", far_wake_coarsening=0.1)


def test_a_lagged_fluid_jacobian_converges_to_the_same_step():
    """Quasi-Newton with the Jacobian rebuilt every 8 steps: the same converged trajectory (the
    Newton loop checks its own convergence), only the iteration count may change."""
    from piezotail_env.kinematics import HarmonicPitch
    from piezotail_env.solvers.reference import CoupledSolver

    f = CFG.frequency_hz(6.0)
    dt = pt.default_time_step(CFG, f)
    n = int(round(2 / f / dt))
    motion = HarmonicPitch(math.radians(8.0), f, ramp_time_s=1.0 / f)
    th, thd, thdd = motion.evaluate(np.arange(n + 1) * dt)
    out = {}
    for interval in (1, 8):
        s = CoupledSolver(CFG, 2e4, dt, fluid="uvlm")
        s.jacobian_interval = interval
        s.reset(thdd[0])
        recs = [s.step(th[i], thd[i], thdd[i]) for i in range(1, n + 1)]
        out[interval] = np.array([[r.state.voltage, r.thrust_n, r.state.q[-2]] for r in recs])
    scale = np.abs(out[1]).max(axis=0)
    assert np.all(np.abs(out[8] - out[1]).max(axis=0) <= 1e-5 * scale)


def test_medium_follows_the_reference_where_the_fast_model_fails():
    """Unimorph, k = 6, R = 20 kOhm, 8 deg: the fast model overstates the harvest 3.7x and the thrust
    4.7x here (docs/fast.md); the medium fidelity keeps the geometric nonlinearity and agrees with
    the reference to ~1-2 % (docs/medium.md)."""
    f = CFG.frequency_hz(6.0)
    a = pt.simulate(CFG, f, 8.0, 2e4, cycles=8, fluid="uvlm").summary()
    b = pt.simulate(CFG, f, 8.0, 2e4, cycles=8, fluid="uvlm", fidelity="medium").summary()
    for name in ("harvested_power_w", "voltage_amplitude_v", "tip_amplitude_ratio"):
        assert b[name] == pytest.approx(a[name], rel=0.02), name
    for name in ("thrust_n", "input_power_w"):
        assert b[name] == pytest.approx(a[name], rel=0.04), name
    assert 2.0 <= b["mean_newton_iterations"] < a["mean_newton_iterations"]


# The issue-5 matrix (benchmarks/bench_medium.py compare; table in docs/medium.md).
_MATRIX = [(False, k, 2e4) for k in (2.0, 4.0, 6.0, 8.0, 11.0)] + [
    (True, k, r) for k in (2.0, 4.0, 6.0, 8.0, 11.0) for r in (1e3, 2e4, 1e6)
]


@pytest.mark.slow
@pytest.mark.parametrize("piezo,k,r", _MATRIX)
def test_medium_meets_the_issue_tolerances_at_8deg(piezo, k, r):
    """Harvested power, voltage and tip amplitude within 5 %, thrust and input power within 10 %."""
    cfg = pt.TailConfig(piezo=piezo)
    f = cfg.frequency_hz(k)
    a = pt.simulate(cfg, f, 8.0, r, cycles=8, fluid="uvlm").summary()
    b = pt.simulate(cfg, f, 8.0, r, cycles=8, fluid="uvlm", fidelity="medium").summary()
    names = {"tip_amplitude_ratio": 0.05, "thrust_n": 0.10, "input_power_w": 0.10}
    if piezo:
        names.update({"harvested_power_w": 0.05, "voltage_amplitude_v": 0.05})
    for name, tol in names.items():
        assert b[name] == pytest.approx(a[name], rel=tol), name


def test_medium_solver_options():
    s = medium_solver(CFG, 2e4, 1e-3)
    assert s.uvlm.far_wake_coarsening == DEFAULT_FAR_WAKE_COARSENING
    assert s.config.newton_tolerance == MEDIUM_NEWTON_TOLERANCE
    assert s.jacobian_interval == MEDIUM_JACOBIAN_INTERVAL
    s = medium_solver(CFG, 2e4, 1e-3, far_wake_coarsening=0.0, uvlm_options={"wake_length_chords": 2.0})
    assert s.uvlm.far_wake_coarsening == 0.0 and s.uvlm.wake_length_chords == 2.0
    with pytest.raises(ValueError, match="fidelity"):
        pt.simulate(CFG, 3.0, fidelity="medium")  # needs fluid="uvlm"
