"""A swimming speed that changes between control intervals (``set_flow_speed``).

In the body frame a change of the swimming speed is a change of the free stream: the stored wake
keeps its shape and convects at the new speed from then on, the shed line moves to shed_offset
U dt behind the trailing edge, and the wake keeps the rows that cover its length at the new U dt.
Once the wake shed at the old speed has left, nothing remembers it: the cycle must be the steady
cycle of a solver built at the new speed."""

import math

import numpy as np
import pytest

from piezotail_env.config import TailConfig
from piezotail_env.fluid.uvlm import UVLMSolver
from piezotail_env.solvers.reference import CoupledSolver
from piezotail_env.solvers.registry import FIDELITIES, fidelity_info, make_solver

F_HZ, THETA0, R_OHM = 6.0, math.radians(8.0), 2e4


def _cycle_means(solver, cycles, steps, switch=None):
    """Per-cycle means (thrust N, harvest W, input power W) of a run from rest; ``switch`` =
    (cycle, speed) changes the flow speed before that cycle."""
    dt = solver.dt
    solver.reset(0.0)
    w = 2.0 * math.pi * F_HZ
    out = []
    for c in range(cycles):
        if switch is not None and c == switch[0]:
            solver.set_flow_speed(switch[1])
        t = (c * steps + np.arange(1, steps + 1)) * dt
        th = THETA0 * np.sin(w * t)
        tr = solver.advance(th, THETA0 * w * np.cos(w * t), -w * w * th)
        out.append((tr.thrust.mean(), np.mean(tr.voltage**2) / R_OHM, tr.input_power.mean()))
    return np.array(out)


@pytest.mark.parametrize(("fidelity", "steps", "cycles"), [("accurate", 48, 11), ("medium", 32, 9)])
def test_after_a_speed_change_the_cycle_is_the_steady_cycle_of_the_new_speed(fidelity, steps, cycles):
    cfg = TailConfig()
    dt = 1.0 / (F_HZ * steps)
    slow = cfg.replace(freestream_speed_m_s=0.25)
    changed = _cycle_means(
        make_solver(fidelity, cfg, dt, R_OHM, min_flow_speed=0.2), cycles, steps, (3, 0.25)
    )
    fresh = _cycle_means(make_solver(fidelity, slow, dt, R_OHM), cycles, steps)
    before = _cycle_means(make_solver(fidelity, cfg, dt, R_OHM), 3, steps)
    # up to the change the run is the one at the old speed, and the old speed's cycle differs by ~9 %
    np.testing.assert_allclose(changed[:3], before, rtol=1e-12)
    assert abs(before[-1, 0] / fresh[2, 0] - 1.0) > 0.05
    # the cycle right after the change still feels the old wake; four cycles later it is forgotten
    assert abs(changed[3, 0] / fresh[3, 0] - 1.0) > 0.02
    np.testing.assert_allclose(changed[-2:], fresh[-2:], rtol=5e-4)


def test_the_accurate_fidelity_follows_the_reference_loop_through_a_speed_change():
    """The accurate and the medium fidelity (the reference's Newton loop) agree through the change
    as they do at a fixed speed (~1 %, docs/accurate.md), cycle by cycle."""
    cfg = TailConfig()
    dt = 1.0 / (F_HZ * 32)
    acc = _cycle_means(make_solver("accurate", cfg, dt, R_OHM, min_flow_speed=0.2), 6, 32, (3, 0.25))
    med = _cycle_means(make_solver("medium", cfg, dt, R_OHM, min_flow_speed=0.2), 6, 32, (3, 0.25))
    np.testing.assert_allclose(acc[2:], med[2:], rtol=0.015)


def test_an_unchanged_speed_changes_nothing():
    cfg = TailConfig()
    dt = 1.0 / (F_HZ * 48)
    plain = _cycle_means(make_solver("accurate", cfg, dt, R_OHM), 3, 48)
    same = _cycle_means(make_solver("accurate", cfg, dt, R_OHM, min_flow_speed=0.2), 3, 48,
                        (1, cfg.freestream_speed_m_s))  # fmt: skip
    np.testing.assert_array_equal(plain, same)


def test_the_wake_keeps_the_rows_that_cover_its_length_at_the_current_speed():
    cfg = TailConfig()
    dt = 1e-3
    uv = UVLMSolver(cfg, dt, min_flow_speed=0.2)
    length = uv.wake_length_chords * cfg.chord_m
    assert uv.wake_capacity == math.ceil(length / (0.2 * dt) - 1e-9)
    rows_at = {u: math.ceil(length / (u * dt) - 1e-9) for u in (0.33, 0.2, 0.5)}
    for u in (0.33, 0.2, 0.5):
        uv.set_flow_speed(u)
        for _ in range(rows_at[0.2] + 5):
            uv.step(0.0, 0.0)
        assert uv.wake_rows == rows_at[u]
        x = uv.wake_vertices()[:, :, 0]
        # the newest rows are U dt apart, the body frame's free stream
        np.testing.assert_allclose(np.diff(x[1:6, 0]), u * dt, rtol=1e-12)


def test_only_the_fidelities_that_declare_it_change_their_speed():
    cfg = TailConfig()
    declared = {n for n in FIDELITIES if fidelity_info(n).variable_flow_speed}
    assert declared == {"reference", "medium", "accurate"}
    for name in FIDELITIES:
        options = {"min_flow_speed": 0.2} if name in declared else {}
        solver = make_solver(name, cfg, 1e-3, R_OHM, **options)
        assert hasattr(solver, "set_flow_speed") == (name in declared)


def test_bad_speeds_are_refused_with_their_range():
    cfg = TailConfig()
    acc = make_solver("accurate", cfg, 1e-3, R_OHM, min_flow_speed=0.2)
    with pytest.raises(ValueError, match="min_flow_speed = 0.2"):
        acc.set_flow_speed(0.1)
    with pytest.raises(ValueError, match="min_flow_speed"):
        acc.set_flow_speed(float("nan"))
    with pytest.raises(ValueError, match=r"min_flow_speed must be in \(0, U_inf = 0.33\]"):
        UVLMSolver(cfg, 1e-3, min_flow_speed=0.5)
    with pytest.raises(ValueError, match="prescribed wake"):
        UVLMSolver(cfg, 1e-3, wake="free", min_flow_speed=0.2)
    free = CoupledSolver(cfg, R_OHM, 1e-3, fluid="uvlm", wake="free")
    with pytest.raises(ValueError, match="prescribed wake"):
        free.set_flow_speed(0.3)
    with pytest.raises(ValueError, match="fluid='uvlm'"):
        CoupledSolver(cfg, R_OHM, 1e-3).set_flow_speed(0.3)
