"""The fast fidelity: frozen-wake linear UVLM with quadratic loads (docs/fast.md)."""

import math

import numpy as np
import pytest
from naive import NaiveFastSolver

import piezotail_env as pt
from piezotail_env.fluid.linear.operators import (
    DEFAULT_WAKE_LUMPING,
    FastOperators,
    OperatorCacheWarning,
    build_operators,
)
from piezotail_env.fluid.uvlm import UVLMSolver
from piezotail_env.fluid.uvlm.wake import wake_groups
from piezotail_env.kinematics import HarmonicPitch
from piezotail_env.solvers import Solver
from piezotail_env.solvers.fast import FastCoupledSolver
from piezotail_env.solvers.reference import CoupledSolver


def simulate_fast(cfg, f, amp, r, cycles):
    return pt.simulate(cfg, f, amp, r, cycles=cycles, fluid="uvlm", fidelity="fast")


def _columns(tr):
    """(n, 6): thrust, lateral force, input power, fluid power, root torque, voltage."""
    return np.column_stack([tr.thrust, tr.lateral_force, tr.input_power, tr.fluid_power, tr.root_torque,
                            tr.voltage])  # fmt: skip


def _pitch(cfg, k, amp_deg, n_steps, ramp_periods=1.0):
    f = cfg.frequency_hz(k)
    dt = pt.default_time_step(cfg, f)
    t = np.arange(n_steps + 1) * dt
    return dt, HarmonicPitch(math.radians(amp_deg), f, ramp_time_s=ramp_periods / f).evaluate(t)


@pytest.fixture(scope="module")
def rigid_ops():
    cfg = pt.TailConfig(rigid=True)
    dt, _ = _pitch(cfg, 4.0, 0.5, 1)
    return cfg, dt, FastOperators(cfg, dt)


def test_rhs_signs_match_the_reference_at_small_state():
    """First-order rhs U (w' - theta) + (w_dot - x theta_dot) equals UVLMSolver.rhs to O(eps^2)."""
    cfg = pt.TailConfig()
    dt = pt.default_time_step(cfg, 5.0)
    ops = FastOperators(cfg, dt)
    uv = UVLMSolver(cfg, dt)
    rng = np.random.default_rng(1)
    eps = 1e-5
    th, thd = 0.3 * eps, 40 * eps
    q, qd = eps * rng.normal(size=ops.n_dof) * 1e-2, eps * rng.normal(size=ops.n_dof)
    geom = uv.prepare(th, q)
    gam_ref = uv.circulation(uv.rhs(geom, thd, qd, np.zeros((ops.n_panels, 3))))
    gam = th * ops.g_theta + thd * ops.g_thetad + ops.z_q @ q + ops.z_v @ qd
    assert np.abs(gam - gam_ref).max() <= 1e-4 * np.abs(gam_ref).max()


@pytest.mark.parametrize("rigid", [True, False])
def test_small_amplitude_per_step_loads_match_the_reference(rigid):
    """theta0 = 0.5 deg, k = 4, 2 periods step by step: the linearisation is exact to first order."""
    cfg = pt.TailConfig(rigid=rigid)
    n = 2 * 96
    dt, (th, thd, thdd) = _pitch(cfg, 4.0, 0.5, n)
    ref = CoupledSolver(cfg, 2e4, dt, fluid="uvlm")
    fs = NaiveFastSolver(cfg, 2e4, dt)
    ref.reset(thdd[0])
    fs.reset(thdd[0])
    r_hist, f_hist = [], []
    for i in range(1, n + 1):
        a = ref.step(th[i], thd[i], thdd[i])
        b = fs.step(th[i], thd[i], thdd[i])
        r_hist.append([a.lateral_force_n, a.thrust_n, a.input_power_w, a.root_torque_n_m, a.state.voltage])
        f_hist.append([b.lateral_force_n, b.thrust_n, b.input_power_w, b.root_torque_n_m, b.state.voltage])
    r_hist, f_hist = np.array(r_hist), np.array(f_hist)
    err = np.abs(f_hist - r_hist).max(axis=0) / np.maximum(np.abs(r_hist).max(axis=0), 1e-300)
    # measured (docs/fast.md): rigid 5e-4, 2e-4, 9e-4, 5e-4; flexible 3.5e-3, 5.3e-3, 3.0e-3, 3.9e-3, 3.8e-3
    assert err[0] < 0.01  # lateral force
    assert err[1] < 0.02  # thrust (second order)
    assert err[2] < 0.02  # input power (second order)
    assert err[3] < 0.01  # root torque
    if not rigid:
        assert err[4] < 0.01  # voltage
    half = n // 2  # mean thrust over the second period
    assert np.mean(f_hist[half:, 1]) == pytest.approx(np.mean(r_hist[half:, 1]), rel=0.01)


@pytest.mark.parametrize(
    "rigid,ny,wake_chords",
    [(True, 10, 3.0), (False, 10, 3.0), (False, 7, 0.25)],  # the last wraps the wake buffer, odd Ny
)
def test_numba_interval_kernel_equals_the_python_step(rigid, ny, wake_chords):
    cfg = pt.TailConfig(rigid=rigid, n_spanwise=ny)
    n = 150
    dt, (th, thd, thdd) = _pitch(cfg, 6.0, 8.0, n)
    a = NaiveFastSolver(cfg, 2e4, dt, uvlm_options={"wake_length_chords": wake_chords})
    if wake_chords < 1.0:
        assert a.ops.capacity < n // 2
    b = FastCoupledSolver(cfg, 2e4, dt, operators=a.ops)
    a.reset(thdd[0])
    b.reset(thdd[0])
    recs = [a.step(th[i], thd[i], thdd[i]) for i in range(1, n + 1)]
    py = np.array([[r.thrust_n, r.lateral_force_n, r.input_power_w, r.fluid_power_w, r.root_torque_n_m,
                    r.state.voltage] for r in recs])  # fmt: skip
    # two kernel calls (a control interval boundary in the middle) == one Python loop
    k1 = b.advance(th[1:70], thd[1:70], thdd[1:70])
    k2 = b.advance(th[70:], thd[70:], thdd[70:])
    kern = np.concatenate([_columns(k1), _columns(k2)])
    scale = np.maximum(np.abs(py).max(axis=0), 1e-300)
    assert np.abs(kern - py).max(axis=0).max() / 1.0 <= 1e-10 * scale.max()
    assert np.all(np.abs(kern - py).max(axis=0) <= 1e-10 * scale)
    if a.beam.n_dof:
        assert np.allclose(a.state.q, b.state.q, rtol=0, atol=1e-12 * np.abs(a.state.q).max())
        assert a.state.voltage == pytest.approx(b.state.voltage, rel=1e-10, abs=1e-14)
    assert np.allclose(a.gw, b.gw, rtol=0, atol=1e-12)


def test_fast_solver_implements_the_solver_protocol():
    cfg = pt.TailConfig()
    dt = pt.default_time_step(cfg, 5.0)
    fs = FastCoupledSolver(cfg, 2e4, dt)
    assert isinstance(fs, Solver)
    with pytest.raises(RuntimeError):
        fs.advance(np.zeros(1), np.zeros(1), np.zeros(1))
    rec = fs.reset(0.0)
    assert len(rec) == 1 and rec.q.shape == (1, fs.n_dof)
    gam, verts = fs.wake_snapshot()  # the frozen planar wake: no rows after a reset
    assert fs.dt == dt and gam.shape == (0, cfg.n_spanwise) and verts.shape == (1, cfg.n_spanwise + 1, 3)
    tr = fs.advance(np.array([0.01]), np.array([0.1]), np.array([0.0]))
    gam, verts = fs.wake_snapshot()
    assert gam.shape == (1, cfg.n_spanwise) and np.all(verts[:, :, 2] == 0.0)
    np.testing.assert_allclose(np.diff(verts[:, 0, 0]), cfg.freestream_speed_m_s * dt)
    assert tr.newton_iterations[0] == 1 and fs.state.t == pytest.approx(dt)
    fs.set_load_resistance(1e6)
    assert fs.load_resistance_ohm == 1e6
    fs.advance(np.array([0.02]), np.array([0.1]), np.array([0.0]))
    with pytest.raises(ValueError):
        FastOperators(cfg, dt, {"te_leg_force": True})


def test_fast_model_is_linear_in_the_amplitude(rigid_ops):
    """Voltage scales with theta0, thrust and input power with theta0^2 (first/second order)."""
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(4.0)
    s1 = simulate_fast(cfg, f, 1.0, 2e4, cycles=4).summary()
    s8 = simulate_fast(cfg, f, 8.0, 2e4, cycles=4).summary()
    assert s8["voltage_amplitude_v"] == pytest.approx(8 * s1["voltage_amplitude_v"], rel=1e-3)
    assert s8["thrust_n"] == pytest.approx(64 * s1["thrust_n"], rel=1e-3)
    assert s8["input_power_w"] == pytest.approx(64 * s1["input_power_w"], rel=1e-3)


# Measured at theta0 = 8 deg, 8 cycles (benchmarks/bench_fast.py compare; full table in docs/fast.md).
# The reference is itself strongly amplitude-dependent: its wake sheet is displaced laterally by the
# trailing-edge excursion (amplitude ~ c theta0 against a wavelength pi c / k), which the planar
# frozen wake of the fast model leaves out (a reference run with its stored wake forced planar
# reproduces the fast model, docs/fast.md). The fast model agrees at 8 deg only where k theta0 is
# small or the tail is stiff relative to the loads; elsewhere (unimorph k = 4-11, bare k = 4-6)
# it is off by 10-300 % and only the small-amplitude tests below hold. These tolerances are the
# measured figures (+ margin), not the 5 % / 10 % targets.
_CASES_8DEG = [
    # piezo, k, R, {quantity: tolerance}
    (True, 2.0, 1e3, {"voltage_amplitude_v": 0.09, "harvested_power_w": 0.07, "tip_amplitude_ratio": 0.01,
                      "thrust_n": 0.06, "input_power_w": 0.10}),
    (True, 2.0, 1e6, {"voltage_amplitude_v": 0.05, "harvested_power_w": 0.06, "tip_amplitude_ratio": 0.01,
                      "thrust_n": 0.06, "input_power_w": 0.10}),
    (False, 11.0, 2e4, {"tip_amplitude_ratio": 0.02, "thrust_n": 0.05, "input_power_w": 0.30}),
]  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("piezo,k,r,tol", _CASES_8DEG)
def test_8deg_summary_vs_reference(piezo, k, r, tol):
    cfg = pt.TailConfig(piezo=piezo)
    f = cfg.frequency_hz(k)
    a = pt.simulate(cfg, f, 8.0, r, cycles=8, fluid="uvlm").summary()
    b = simulate_fast(cfg, f, 8.0, r, cycles=8).summary()
    for name, t in tol.items():
        assert b[name] == pytest.approx(a[name], rel=t), name


@pytest.mark.slow
@pytest.mark.parametrize("piezo,k,amp", [(True, 6.0, 0.125), (False, 4.0, 0.5), (True, 11.0, 0.5)])
def test_small_amplitude_summary_vs_reference_near_resonance(piezo, k, amp):
    """Where 8 deg fails, the linear regime still agrees to ~1 %. The error falls as theta0^2
    (unimorph k = 6, the in-water resonance: 2.4 % on A/A_inf at 0.5 deg, 0.16 % at 0.125 deg)."""
    cfg = pt.TailConfig(piezo=piezo)
    f = cfg.frequency_hz(k)
    a = pt.simulate(cfg, f, amp, 2e4, cycles=8, fluid="uvlm").summary()
    b = simulate_fast(cfg, f, amp, 2e4, cycles=8).summary()
    names = ["tip_amplitude_ratio", "thrust_n", "input_power_w"]
    if piezo:
        names += ["voltage_amplitude_v", "harvested_power_w"]
    for name in names:
        assert b[name] == pytest.approx(a[name], rel=0.02), name


def test_operator_cache_roundtrip_and_corruption(tmp_path):
    cfg = pt.TailConfig(n_spanwise=4, n_chordwise=4)
    dt = pt.default_time_step(cfg, 5.0)
    opts = {"wake_length_chords": 0.5}
    built = build_operators(cfg, dt, opts, cache_dir=tmp_path)
    files = list(tmp_path.glob("fast-*.npz"))
    assert len(files) == 1
    loaded = build_operators(cfg, dt, opts, cache_dir=tmp_path)
    assert loaded.stations is None  # came from the file
    for name in ("ainv", "wake_op", "wake_half_a", "wake_half_b", "group_start", "p_gen", "z_q"):
        assert np.array_equal(getattr(loaded, name), getattr(built, name))
    assert loaded.capacity == built.capacity and loaded.dt == built.dt
    a = FastCoupledSolver(cfg, 2e4, dt, operators=built)
    b = FastCoupledSolver(cfg, 2e4, dt, operators=loaded)
    a.reset()
    b.reset()
    th = np.linspace(0.0, 0.1, 20)
    assert np.array_equal(_columns(a.advance(th, th, th)), _columns(b.advance(th, th, th)))
    # another configuration gets another file
    build_operators(cfg.replace(fluid_density=998.0), dt, opts, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("fast-*.npz"))) == 2
    # corrupt: flip bytes in the middle, then truncate; both are detected and rebuilt
    raw = bytearray(files[0].read_bytes())
    raw[len(raw) // 2 : len(raw) // 2 + 64] = b"\x00" * 64
    files[0].write_bytes(bytes(raw))
    with pytest.warns(OperatorCacheWarning):
        again = build_operators(cfg, dt, opts, cache_dir=tmp_path)
    assert again.stations is not None  # rebuilt, not loaded
    assert np.array_equal(again.wake_op, built.wake_op)
    files[0].write_bytes(files[0].read_bytes()[:100])
    with pytest.warns(OperatorCacheWarning):
        assert build_operators(cfg, dt, opts, cache_dir=tmp_path).stations is not None
    assert build_operators(cfg, dt, opts, cache_dir=tmp_path).stations is None  # the rewritten file


def test_energy_budget_closes():
    """Root power = electrical + fluid power (the second-order fluid power is consistent with the
    first-order root moment and generalized force): 4e-5 at k = 6, 8 deg, measured."""
    cfg = pt.TailConfig()
    s = simulate_fast(cfg, cfg.frequency_hz(6.0), 8.0, 2e4, cycles=10).summary()
    assert abs(s["energy_balance_residual"]) < 1e-3


def test_wake_lumping_groups_and_error():
    """Groups grow geometrically; lumping 0 is every row exact; the default changes an 8 deg run
    at k = 6 (unimorph, near its in-water resonance) by < 1e-4 (docs/fast.md, "Wake lumping")."""
    starts = wake_groups(400, 1.0, 5.0, 0.2)
    sizes = np.diff(starts)
    assert starts[0] == 0 and starts[-1] == 400 and np.all(sizes >= 1)
    assert np.all(sizes[:-1] <= np.maximum(1, 0.2 * (5.0 + starts[:-2]) + 1e-12))
    assert np.array_equal(wake_groups(50, 1.0, 5.0, 0.0), np.arange(51))
    with pytest.raises(ValueError, match="wake_lumping"):
        wake_groups(10, 1.0, 1.0, -0.1)
    cfg = pt.TailConfig(piezo=True)
    f = cfg.frequency_hz(6.0)
    dt = pt.default_time_step(cfg, f)
    n = int(4 * round(1.0 / (f * dt)))
    th, thd, thdd = HarmonicPitch(np.radians(8.0), f, ramp_time_s=1.0 / f).evaluate(np.arange(n + 1) * dt)
    outs = []
    for lumping in (0.0, DEFAULT_WAKE_LUMPING):
        fs = FastCoupledSolver(cfg, 2e4, dt, wake_lumping=lumping)
        fs.reset(thdd[0])
        outs.append(_columns(fs.advance(th[1:], thd[1:], thdd[1:])))
        if lumping == 0.0:
            assert fs.ops.n_groups == fs.ops.capacity
        else:
            assert fs.ops.n_groups < fs.ops.capacity // 10
    exact, lumped = outs
    scale = np.abs(exact).max(axis=0)
    assert np.all(np.abs(lumped - exact).max(axis=0) <= 1e-4 * scale)
