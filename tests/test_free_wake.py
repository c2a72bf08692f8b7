"""The free wake's convection: the time-integration order on a textbook case (a co-rotating pair
of vortex filaments), and its cost-saving evaluations (span symmetry, float32) against the exact
all-pairs evaluation."""

import math

import numpy as np
import pytest
from motions import pitch_and_bend

import piezotail_env as pt
from piezotail_env.fluid.uvlm import UVLMSolver
from piezotail_env.fluid.uvlm.kernels import induced_velocity, induced_velocity_cores
from piezotail_env.fluid.uvlm.wake import WakeBuffer
from piezotail_env.fluid.uvlm.wake_models import (
    BLASIUS_ETA_99,
    LAMB_OSEEN_ALPHA,
    WATER_KINEMATIC_VISCOSITY_M2_S,
    FreeWake,
    PrescribedWake,
    trailing_edge_boundary_layer_m,
)
from piezotail_env.kinematics import HarmonicPitch
from piezotail_env.solvers.reference import CoupledSolver


def _corotating_pair(
    scheme, n_steps, d=0.01, gamma=1e-3, ny=40, span=4.0, core=1e-3, quarter_turns=1.0, nu=None
):
    """Two straight filaments of circulation gamma (m^2/s), d apart, 400 d long (a 2-D pair at the
    middle vertices), stored as wake lines 1 and 2; the shed line carries -2 gamma 1000 m away.
    In 2-D they turn about their midpoint at Omega = gamma / (pi d^2). Marched over
    ``quarter_turns`` quarter turns of that rate, with a vortex core of ``core`` d (grown as a
    Lamb-Oseen core with the viscosity ``nu``, if given); returns the middle vertices of both and
    the turn angle (deg)."""
    wake = WakeBuffer(3, ny)
    y = np.linspace(-span / 2, span / 2, ny + 1)

    def line(x, z):
        return np.stack([np.full(ny + 1, x), y, np.full(ny + 1, z)], axis=-1)

    wake.shed(line(0.0, -d / 2), np.full(ny, -gamma))  # line 2: -Gamma_2 = gamma on its spanwise legs
    wake.shed(line(0.0, d / 2), np.full(ny, -2 * gamma))  # line 1: Gamma_2 - Gamma_1 = gamma
    far = line(-1e3, 0.0)
    conv = FreeWake(span_symmetry=True, scheme=scheme, core_growth_viscosity=nu)
    omega = gamma / (math.pi * d * d)
    dt = quarter_turns * 0.5 * math.pi / omega / n_steps
    for _ in range(n_steps):
        conv.convect(wake, far, np.zeros((7, 0)), 0.0, dt, (core * d) ** 2)
        wake.version += 1  # the bookkeeping of a shed row, without one: the history stays valid
    s = wake.slots()
    a, b = wake.lines[s[0], ny // 2], wake.lines[s[1], ny // 2]
    return a, b, math.degrees(math.atan2(a[0] - b[0], a[2] - b[2]))


def test_the_free_wake_convection_orders_on_a_corotating_vortex_pair():
    """Forward Euler converges at first order, Adams-Bashforth 2 at second (errors against a
    3200-step AB2 run at 50-400 steps per quarter turn; measured orders 0.97-0.99 and 2.01-2.02);
    the turn is the 2-D pair's, 90 deg in a quarter period, to 0.002 deg."""
    ref_a, ref_b, angle = _corotating_pair("ab2", 3200)
    assert angle == pytest.approx(90.0, abs=2e-3)
    assert np.linalg.norm(ref_a - ref_b) == pytest.approx(0.01, rel=1e-4)
    for scheme, order in (("euler", 1.0), ("ab2", 2.0)):
        errs = []
        for n in (50, 100, 200):
            a, b, _ = _corotating_pair(scheme, n)
            errs.append(np.linalg.norm(a - ref_a) + np.linalg.norm(b - ref_b))
        observed = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
        np.testing.assert_allclose(observed, order, atol=0.1)


@pytest.mark.parametrize("core", [0.5, 1.0, 2.0])
def test_a_vortex_core_slows_the_pair_as_the_scully_vortex_does(core):
    """With the algebraic core r_c the kernel is Scully's vortex, v = Gamma h / (2 pi (h^2 + r_c^2))
    at a distance h from a long filament, so the pair turns at Omega = Gamma / (pi (d^2 + r_c^2)):
    over the time of a core-free quarter turn, (90 deg) d^2 / (d^2 + r_c^2), at constant spacing."""
    a, b, angle = _corotating_pair("ab2", 800, core=core)
    assert angle == pytest.approx(90.0 / (1.0 + core**2), abs=5e-3)
    assert np.linalg.norm(a - b) == pytest.approx(0.01, rel=1e-4)


def test_a_core_growing_with_age_slows_the_pair_as_a_diffusing_lamb_oseen_pair():
    """With r_c^2 = r_0^2 + 4 alpha nu t the pair turns at Gamma / (pi (d^2 + r_c(t)^2)), so by time T
    it has turned (Gamma / (4 pi alpha nu)) ln((d^2 + r_0^2 + 4 alpha nu T) / (d^2 + r_0^2)): with
    nu chosen so that the core's area reaches d^2 pi at T (a core-free quarter turn), 90 ln 2 = 62.4 deg.
    The two lines start one and two steps old, an error of first order in dt (0.08 deg here)."""
    d, gamma, r0 = 0.01, 1e-3, 1e-3 * 0.01
    t_end = 0.5 * math.pi / (gamma / (math.pi * d * d))
    nu = d * d / (4.0 * LAMB_OSEEN_ALPHA * t_end)
    _, _, angle = _corotating_pair("ab2", 800, d=d, gamma=gamma, nu=nu)
    grow = 4.0 * LAMB_OSEEN_ALPHA * nu
    expected = math.degrees(
        gamma / (math.pi * grow) * math.log((d * d + r0 * r0 + grow * t_end) / (d * d + r0 * r0))
    )
    assert expected == pytest.approx(90.0 * math.log(2.0), abs=1e-3)  # (pi / 2) ln 2, r_0 -> 0
    assert angle == pytest.approx(expected, abs=0.2)


def test_cores_per_segment_equal_the_one_core_kernel_when_they_are_equal():
    rng = np.random.default_rng(3)
    points, seg = rng.normal(size=(40, 3)), rng.normal(size=(7, 90))
    one, each = np.zeros((40, 3)), np.zeros((40, 3))
    induced_velocity(points, seg, 0.04, one)
    induced_velocity_cores(points, seg, np.full(90, 0.04), each)
    np.testing.assert_allclose(each, one, rtol=1e-13, atol=1e-15)
    bigger = np.zeros((40, 3))
    induced_velocity_cores(points, seg, np.r_[np.full(45, 0.04), np.full(45, 0.09)], bigger)
    assert not np.allclose(bigger, one)


def test_ab2_starts_over_after_a_reset_and_refuses_unknown_schemes():
    with pytest.raises(ValueError, match="scheme"):
        FreeWake(scheme="rk4")
    a1, _, _ = _corotating_pair("euler", 1)
    a2, _, _ = _corotating_pair("ab2", 1)  # one step: no history yet, Euler's step
    np.testing.assert_array_equal(a1, a2)


class _Probe(FreeWake):
    """The all-pairs convection, which at the step with ``at`` stored rows also evaluates the
    velocity in the cheaper ways (on the same wake, shed line and bound lattice)."""

    def __init__(self, at):
        super().__init__(span_symmetry=False, single_precision=False)
        self.at = at
        self.seen = None

    def convect(self, wake, te_line, bound_segments, speed, dt, core2):
        if wake.count == self.at:
            self.seen = [FreeWake(sym, single).velocity(wake, te_line, bound_segments, speed, core2)
                         for sym, single in ((False, False), (True, False), (True, True))]  # fmt: skip
        return super().convect(wake, te_line, bound_segments, speed, dt, core2)


def test_span_symmetry_and_float32_change_the_free_wake_velocity_by_round_off_only():
    """A coupled unimorph run with a free wake, k = 6, 8 deg, at 60 rows: the velocity at every wake
    vertex from the y <= 0 half mirrored equals the all-pairs one to 1e-12 (the wake is symmetric
    to round-off there), and with the far wake segments in float32 to 1e-5 of the largest."""
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(6.0)
    dt = pt.default_time_step(cfg, f)
    th, thd, thdd = HarmonicPitch(math.radians(8.0), f, ramp_time_s=1.0 / f).evaluate(dt * np.arange(62))
    s = CoupledSolver(cfg, 2e4, dt, fluid="uvlm", wake="free")
    probe = _Probe(60)
    s.uvlm.wake_convection = probe
    s.reset(thdd[0])
    s.advance(th[1:], thd[1:], thdd[1:])
    exact, mirrored, single = probe.seen
    scale = np.abs(exact).max()
    assert np.abs(mirrored - exact).max() < 1e-12 * scale
    err = np.abs(single - exact).max()
    assert 1e-12 * scale < err < 1e-5 * scale


class _CoreProbe(FreeWake):
    """The free wake, recording the core (m^2) each convection is given."""

    def __init__(self):
        super().__init__(span_symmetry=True)
        self.cores = []

    def convect(self, wake, te_line, bound_segments, speed, dt, core2):
        self.cores.append(core2)
        return super().convect(wake, te_line, bound_segments, speed, dt, core2)


def _free_wake_run(n_steps, **uvlm_options):
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(6.0)
    dt = pt.default_time_step(cfg, f)
    th, thd, thdd = HarmonicPitch(math.radians(8.0), f, ramp_time_s=1.0 / f).evaluate(
        dt * np.arange(n_steps + 1)
    )
    s = CoupledSolver(cfg, 2e4, dt, fluid="uvlm", wake="free", uvlm_options=uvlm_options)
    s.reset(thdd[0])
    return s, s.advance(th[1:], thd[1:], thdd[1:])


def test_the_convection_core_moves_the_wake_and_leaves_the_body_on_its_own_core():
    """``convection_core_radius`` is the core of the velocity that convects the free wake only: the
    convection sees (r_conv c)^2, the body's influence matrix keeps core_radius; left out, it is
    core_radius on a bare UVLMSolver; a larger one slows the sheet's self-induction."""
    c = pt.TailConfig().chord_m
    probe = _CoreProbe()
    s, regularised = _free_wake_run(24, core_radius=1e-2, convection_core_radius=5e-2, wake=probe)
    assert probe.cores == [pytest.approx((5e-2 * c) ** 2)] * 24
    assert s.uvlm.core_radius_squared == pytest.approx((1e-2 * c) ** 2)
    _, plain = _free_wake_run(24, core_radius=1e-2, convection_core_radius=1e-2)
    assert not np.array_equal(plain.thrust, regularised.thrust)
    assert probe.peak_speed > 0.0
    assert UVLMSolver(pt.TailConfig(), wake="free", core_radius=1e-2).convection_core_radius == 1e-2


def test_on_the_coupled_tail_each_wake_line_ages_one_step_per_step_and_its_core_grows():
    """With core growth, after 30 steps wake line m is m steps old (the shed line 0) and the run
    differs from the fixed core's."""
    conv = FreeWake(span_symmetry=True, core_growth_viscosity=WATER_KINEMATIC_VISCOSITY_M2_S)
    s, grown = _free_wake_run(30, core_radius=1e-2, wake=conv)
    wake = s.uvlm.wake
    np.testing.assert_allclose(conv.line_ages(wake), s.dt * np.arange(wake.count + 1), rtol=1e-12)
    _, fixed = _free_wake_run(30, core_radius=1e-2, wake=FreeWake(span_symmetry=True))
    assert not np.array_equal(grown.thrust, fixed.thrust)


def test_bad_convection_cores_and_wake_objects_name_the_parameter():
    cfg = pt.TailConfig()
    with pytest.raises(ValueError, match="convection_core_radius needs wake='free'"):
        UVLMSolver(cfg, wake="prescribed", convection_core_radius=0.05)
    for bad in (-0.1, 0.5, True, "0.1"):
        with pytest.raises(ValueError, match=r"convection_core_radius .* must be in \[0, 0.5\)"):
            UVLMSolver(cfg, wake="free", convection_core_radius=bad)
    for bad in (-1e-6, 2.0, True):
        with pytest.raises(ValueError, match="core_growth_viscosity must be a kinematic viscosity"):
            FreeWake(core_growth_viscosity=bad)
    with pytest.raises(ValueError, match="core_growth_viscosity needs single_precision=False"):
        FreeWake(core_growth_viscosity=1e-6, single_precision=True)
    with pytest.raises(ValueError, match=r"uvlm_options\['wake'\] must be a 'free'"):
        CoupledSolver(cfg, 2e4, 1e-3, fluid="uvlm", wake="free", uvlm_options={"wake": "prescribed"})


def test_simulate_passes_solver_options_to_the_fidelity():
    """simulate(solver_options=...) reaches the reference's UVLM (here its wake length), and refuses
    options that are simulate()'s own arguments."""
    cfg = pt.TailConfig()
    short = pt.simulate(cfg, 2.0, cycles=2, fluid="uvlm", average_cycles=1, ramp_cycles=0.5,
                        solver_options={"uvlm_options": {"wake_length_chords": 0.5}})  # fmt: skip
    full = pt.simulate(cfg, 2.0, cycles=2, fluid="uvlm", average_cycles=1, ramp_cycles=0.5)
    assert short.wake_vertices.shape[0] < full.wake_vertices.shape[0]
    with pytest.raises(ValueError, match=r"solver_options must not set \['wake'\]"):
        pt.simulate(cfg, 2.0, cycles=2, fluid="uvlm", solver_options={"wake": "free"})
    with pytest.raises(ValueError, match="solver_options must be a dict"):
        pt.simulate(cfg, 2.0, cycles=2, fluid="uvlm", solver_options=[("wake", "free")])


class _FrozenProbe(FreeWake):
    """The all-free convection, which at the step with ``at`` stored rows also evaluates the
    velocity with a frozen far wake beyond ``free`` rows, and keeps the wake lines before and after
    a frozen convection of a copy of that wake."""

    def __init__(self, at, free):
        super().__init__(span_symmetry=True)
        self.at, self.free = at, free
        self.seen = None

    def convect(self, wake, te_line, bound_segments, speed, dt, core2):
        if wake.count == self.at:
            frozen = FreeWake(span_symmetry=True, free_rows=self.free)
            before = wake.ordered_lines(te_line)
            copy = WakeBuffer(wake.capacity, wake.ny)
            copy.lines[:], copy.gamma[:] = wake.lines, wake.gamma
            copy.head, copy.count, copy.version = wake.head, wake.count, wake.version
            frozen.convect(copy, te_line, bound_segments, speed, dt, core2)
            self.seen = (
                FreeWake(span_symmetry=True).velocity(wake, te_line, bound_segments, speed, core2),
                frozen.velocity(wake, te_line, bound_segments, speed, core2),
                before[1:],
                copy.lines[copy.slots()],
                speed * dt,
            )
        return super().convect(wake, te_line, bound_segments, speed, dt, core2)


def test_a_frozen_far_wake_moves_with_the_free_stream_and_leaves_the_free_lines_exact():
    """A coupled unimorph run, k = 6, 8 deg, at 60 stored rows: with 20 free rows the shed line and
    the 20 newest lines get the all-pairs velocity to round-off (the frozen lines still act on
    them), the 40 older ones the free stream (U, 0, 0), and a convection moves those by U dt
    exactly."""
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(6.0)
    dt = pt.default_time_step(cfg, f)
    th, thd, thdd = HarmonicPitch(math.radians(8.0), f, ramp_time_s=1.0 / f).evaluate(dt * np.arange(62))
    s = CoupledSolver(cfg, 2e4, dt, fluid="uvlm", wake="free")
    probe = _FrozenProbe(60, 20)
    s.uvlm.wake_convection = probe
    s.reset(thdd[0])
    s.advance(th[1:], thd[1:], thdd[1:])
    exact, frozen, before, after, step = probe.seen
    npl = cfg.n_spanwise + 1
    n_free = 21 * npl  # the shed line and 20 stored lines
    scale = np.abs(exact).max()
    np.testing.assert_allclose(frozen[:n_free], exact[:n_free], rtol=0, atol=1e-13 * scale)
    np.testing.assert_array_equal(
        frozen[n_free:], np.tile([cfg.freestream_speed_m_s, 0.0, 0.0], (40 * npl, 1))
    )
    assert np.abs(exact[n_free:, 2]).max() > 1e-3 * scale  # the all-free lines do move across
    np.testing.assert_allclose(after[20:] - before[20:], np.broadcast_to([step, 0.0, 0.0], (40, npl, 3)),
                               rtol=0, atol=1e-15)  # fmt: skip
    assert np.abs(after[:20] - before[:20] - [step, 0.0, 0.0]).max() > 1e-3 * step


def test_free_rows_covering_the_whole_wake_is_the_all_free_wake_bit_for_bit():
    s, plain = _free_wake_run(30, core_radius=1e-2)
    own = {"span_symmetry": True, "single_precision": True, "stride": s.uvlm.wake_convection.stride}
    _, covered = _free_wake_run(30, core_radius=1e-2, wake=FreeWake(free_rows=s.uvlm.wake.capacity, **own))
    np.testing.assert_array_equal(plain.thrust, covered.thrust)
    _, frozen = _free_wake_run(30, core_radius=1e-2, wake=FreeWake(free_rows=10, **own))
    assert not np.array_equal(plain.thrust, frozen.thrust)
    for bad in (0, -3, 2.5, True, "10"):
        with pytest.raises(ValueError, match="free_rows must be an integer >= 1"):
            FreeWake(free_rows=bad)


def test_the_boundary_layer_core_is_blasius_delta_99_at_the_trailing_edge():
    """The Blasius equation f''' + f f'' / 2 = 0 (f = f' = 0 at the wall, f' -> 1), solved by
    shooting, reaches u / U = 0.99 at eta = 4.9099 (the constant, to 1e-3); for Table 1's tail in
    water (Re_c = 2.97e4) delta_99 = 0.0285 c."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    def edge_speed(f2):
        sol = solve_ivp(
            lambda _, y: [y[1], y[2], -0.5 * y[0] * y[2]], (0.0, 12.0), [0.0, 0.0, f2], rtol=1e-10, atol=1e-12
        )
        return sol.y[1, -1] - 1.0

    f2 = brentq(edge_speed, 0.2, 0.5, xtol=1e-12)
    assert f2 == pytest.approx(0.33206, abs=1e-5)  # the wall shear of the textbooks
    sol = solve_ivp(lambda _, y: [y[1], y[2], -0.5 * y[0] * y[2]], (0.0, 12.0), [0.0, 0.0, f2], rtol=1e-10,
                    atol=1e-12, dense_output=True)  # fmt: skip
    eta99 = brentq(lambda eta: sol.sol(eta)[1] - 0.99, 3.0, 7.0, xtol=1e-10)
    assert eta99 == pytest.approx(BLASIUS_ETA_99, abs=1e-3)
    cfg = pt.TailConfig()
    d99 = trailing_edge_boundary_layer_m(
        cfg.chord_m, cfg.freestream_speed_m_s, WATER_KINEMATIC_VISCOSITY_M2_S
    )
    assert d99 / cfg.chord_m == pytest.approx(0.0285, abs=5e-5)
    for bad in (0.0, -1.0, math.inf, True):
        with pytest.raises(ValueError, match="speed_m_s must be a positive finite number"):
            trailing_edge_boundary_layer_m(0.09, bad, 1e-6)


def test_the_coupled_free_wake_defaults_to_the_converged_settings():
    """CoupledSolver(wake="free") takes the body core 1e-2 c, the trailing-edge boundary layer's
    delta_99 as convection core, span symmetry, a frozen far wake beyond 1 chord, the velocity on
    free lines at most 0.4 cores apart and the far wake in float32; uvlm_options override them; a
    Reynolds number too low for a thin boundary layer is refused."""
    cfg = pt.TailConfig()
    dt = pt.default_time_step(cfg, 7.0)
    s = CoupledSolver(cfg, 2e4, dt, fluid="uvlm", wake="free")
    d99 = trailing_edge_boundary_layer_m(
        cfg.chord_m, cfg.freestream_speed_m_s, WATER_KINEMATIC_VISCOSITY_M2_S
    )
    assert s.uvlm.core_radius == 1e-2
    assert s.uvlm.convection_core_radius == pytest.approx(d99 / cfg.chord_m, rel=1e-12)
    conv = s.uvlm.wake_convection
    assert isinstance(conv, FreeWake) and conv.span_symmetry and conv.single_precision
    assert conv.free_rows == math.ceil(cfg.chord_m / (cfg.freestream_speed_m_s * dt) - 1e-9)
    assert conv.free_rows < s.uvlm.wake_capacity  # 1 of the 3 chords
    assert s.uvlm.far_wake_single_precision
    spacing = conv.stride * cfg.freestream_speed_m_s * dt  # of the evaluated lines: <= 0.4 cores
    assert conv.stride == 2 and spacing <= 0.4 * d99 < spacing + cfg.freestream_speed_m_s * dt
    own = CoupledSolver(cfg, 2e4, dt, fluid="uvlm", wake="free",
                        uvlm_options={"convection_core_radius": 0.1, "wake": FreeWake()})  # fmt: skip
    assert own.uvlm.convection_core_radius == 0.1 and own.uvlm.wake_convection.free_rows is None
    slow = cfg.replace(freestream_speed_m_s=1e-3)  # Re_c = 90
    with pytest.raises(ValueError, match="a free wake needs a chord Reynolds number"):
        CoupledSolver(slow, 2e4, dt, fluid="uvlm", wake="free")


class _StrideProbe(PrescribedWake):
    """The prescribed wake (a smooth sheet), which at the step with ``at`` stored rows evaluates the
    free wake's velocity on it, at the trailing-edge boundary layer's core, with each stride."""

    def __init__(self, at, strides, core2):
        self.at, self.strides, self.core2, self.seen = at, strides, core2, None

    def convect(self, wake, te_line, bound_segments, speed, dt, core2):
        if wake.count == self.at:
            self.seen = {s: FreeWake(span_symmetry=True, stride=s).velocity(
                wake, te_line, bound_segments, speed, self.core2) for s in (1, *self.strides)}  # fmt: skip
        return super().convect(wake, te_line, bound_segments, speed, dt, core2)


def test_a_stride_is_exact_on_its_lines_and_interpolates_to_second_order_between_them():
    """The sheet shed by the coupled unimorph tail, k = 6, 8 deg, at 150 rows (prescribed, so
    smooth): with a stride s the free wake's velocity at the shed line, every s-th line and the
    last one equals every line's; between them it is the linear interpolation, whose error falls
    4x from s = 4 to s = 2 (second order in the line spacing) and is 2 % of the largest induced
    velocity at s = 2, the converged free wake's stride at k = 6 (0.38 cores)."""
    cfg = pt.TailConfig()
    f = cfg.frequency_hz(6.0)
    dt = pt.default_time_step(cfg, f)
    th, thd, thdd = HarmonicPitch(math.radians(8.0), f, ramp_time_s=1.0 / f).evaluate(dt * np.arange(152))
    d99 = trailing_edge_boundary_layer_m(
        cfg.chord_m, cfg.freestream_speed_m_s, WATER_KINEMATIC_VISCOSITY_M2_S
    )
    s = CoupledSolver(cfg, 2e4, dt, fluid="uvlm")
    probe = _StrideProbe(150, (2, 4), d99**2)
    s.uvlm.wake_convection = probe
    s.reset(thdd[0])
    s.advance(th[1:], thd[1:], thdd[1:])
    npl = cfg.n_spanwise + 1
    exact = probe.seen[1].reshape(-1, npl, 3)
    induced = np.abs(exact - [cfg.freestream_speed_m_s, 0.0, 0.0]).max()
    errors = {}
    for stride in (2, 4):
        lines = FreeWake(stride=stride).evaluated_lines(150)
        assert lines[0] == 0 and lines[-1] == 150 and np.all(np.diff(lines) <= stride)
        v = probe.seen[stride].reshape(-1, npl, 3)
        np.testing.assert_allclose(v[lines], exact[lines], rtol=0, atol=1e-13 * induced)
        between = np.setdiff1d(np.arange(151), lines)
        errors[stride] = np.abs(v[between] - exact[between]).max() / induced
    assert errors[2] < 0.025
    assert 3.0 < errors[4] / errors[2] < 5.0
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="stride must be an integer >= 1"):
            FreeWake(stride=bad)


def test_the_body_sees_the_far_wake_in_float32_to_round_off():
    """UVLMSolver(far_wake_single_precision=True): over 40 steps of a pitching, bending tail with a
    prescribed wake the loads agree with float64's to 1e-5 of their scale, and differ."""
    cfg = pt.TailConfig()
    dt = pt.default_time_step(cfg, 6.0)
    runs = []
    for single in (False, True):
        s = UVLMSolver(cfg, dt, far_wake_single_precision=single)
        runs.append(np.array([np.concatenate([r.force_n, r.generalized_force, r.bound_circulation.ravel()])
                              for r in pitch_and_bend(s)]))  # fmt: skip
    scale = np.abs(runs[0]).max(axis=0) + 1e-9 * np.abs(runs[0]).max()  # the side force is 0
    err = np.abs(runs[1] - runs[0]).max(axis=0)
    assert np.all(err <= 1e-5 * scale) and err.max() > 0.0
    for bad in (1, "yes", None):
        with pytest.raises(ValueError, match="far_wake_single_precision must be True or False"):
            UVLMSolver(cfg, dt, far_wake_single_precision=bad)
