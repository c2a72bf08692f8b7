"""The beam + circuit marched in vacuo (fluid="none"): energy, accuracy order, eqs. 28-30."""

import math

import numpy as np
import pytest

import piezotail_env as pt
from piezotail_env.simulate import MIN_STEPS_PER_PERIOD, default_time_step

CFG = pt.TailConfig()


@pytest.mark.parametrize(
    ("f", "r", "cycles"),
    [(2.0, 2e4, 30), (6.7, 1.2e5, 150), (13.0, 2e4, 150), (13.0, 1e6, 150), (20.0, 7.5e3, 150)],
)
def test_root_power_equals_electrical_power_over_a_steady_cycle(f, r, cycles):
    """No damping, no fluid: mean(tau theta_t) = mean(V^2/R) over the last cycles: to 0.1 % with
    both per level (the balance residual), to O((omega dt)^2) = 0.15 % at 96 steps per period
    against the step-averaged harvest (0.09 %, 0.03 %, 0.007 % at 96, 192, 384 steps, measured at
    6.7 Hz)."""
    s = pt.simulate(CFG, f, 8.0, r, cycles=cycles, ramp_cycles=cycles // 6).summary()
    assert s["damping_power_w"] == 0.0
    assert abs(s["energy_balance_residual"]) < 1e-3
    assert s["root_power_w"] == pytest.approx(s["harvested_power_w"], rel=2e-3)


def test_energy_balance_with_structural_damping():
    cfg = CFG.replace(damping_ratio=0.02)
    s = pt.simulate(cfg, 13.0, 8.0, 2e4, cycles=30, ramp_cycles=5).summary()
    assert s["damping_power_w"] > s["harvested_power_w"] > 0
    assert s["root_power_w"] == pytest.approx(s["harvested_power_w"] + s["damping_power_w"], rel=1e-3)


@pytest.mark.parametrize("quantity", ["tip_slope", "voltage"])
def test_time_marching_is_second_order(quantity):
    """Halving dt divides the error of the whole time history by ~4 (trapezoidal Newmark, eq. 35)."""
    f, period = 9.0, 1 / 9.0
    ns = (96, 192, 384, 1536)  # asymptotic once the 33 Hz mode is resolved (omega_1 dt < 0.25)
    runs = {n: pt.simulate(CFG, f, 8.0, 3e4, cycles=3, ramp_cycles=1.0, dt=period / n) for n in ns}
    ref = getattr(runs[1536], quantity)
    err = {n: np.max(np.abs(getattr(runs[n], quantity) - ref[:: 1536 // n])) for n in ns[:3]}
    for coarse, fine in ((96, 192), (192, 384)):
        assert 1.8 < math.log2(err[coarse] / err[fine]) < 2.2


def test_default_time_step_rule():
    # the paper's U dt / c = 1/33 at low frequency, never fewer than MIN_STEPS_PER_PERIOD per period
    assert default_time_step(CFG.replace(freestream_speed_m_s=3.3), 0.1) == pytest.approx(
        10.0 / math.ceil(10.0 / CFG.replace(freestream_speed_m_s=3.3).paper_time_step_s)
    )
    for f in (2.0, 6.7, 13.0):
        dt = default_time_step(CFG, f)
        assert dt <= CFG.paper_time_step_s
        n = 1 / (f * dt)
        assert n == pytest.approx(round(n)) and round(n) >= MIN_STEPS_PER_PERIOD


@pytest.mark.parametrize(("f", "r"), [(3.0, 1e3), (6.7, 2e4), (13.0, 1e5), (13.0, 1e8)])
def test_simulated_voltage_follows_eq_28_from_the_simulated_slope(f, r):
    s = pt.simulate(CFG, f, 8.0, r, cycles=40, ramp_cycles=6).summary()
    from piezotail_env.structure.electrics import voltage_amplitude_v

    expected = voltage_amplitude_v(
        s["te_slope_amplitude_rad"], r, CFG.capacitance_f, CFG.coupling_n_m_per_v, 2 * math.pi * f
    )
    assert s["voltage_amplitude_v"] == pytest.approx(expected, rel=5e-3)
    assert s["harvested_power_w"] == pytest.approx(s["harvested_power_eq29_w"], rel=1e-2)
    assert s["voltage_rms_v"] == pytest.approx(s["voltage_amplitude_v"] / math.sqrt(2), rel=5e-3)


def test_short_circuit_gives_no_voltage_and_open_circuit_saturates():
    f = 6.7
    v = {
        r: pt.simulate(CFG, f, 8.0, r, cycles=20, ramp_cycles=4).summary()["voltage_amplitude_v"]
        for r in (1e-2, 1e2, 1e10, 1e12)
    }
    assert v[1e-2] < 1e-3 * v[1e2]  # V ~ R Theta omega slope for R C omega << 1
    assert v[1e12] == pytest.approx(v[1e10], rel=1e-3)
    assert v[1e10] > 100 * v[1e2]


def test_simulated_power_peaks_at_r_opt():
    f = 6.7
    r_opt = CFG.optimal_resistance_ohm(f)
    x = np.linspace(-1.0, 1.0, 9)  # log10(R / R_opt)
    p = [
        pt.simulate(CFG, f, 8.0, r_opt * 10**xi, cycles=20, ramp_cycles=4).summary()["harvested_power_w"]
        for xi in x
    ]
    j = int(np.argmax(p))
    assert 0 < j < len(x) - 1
    c2, c1, _ = np.polyfit(x[j - 1 : j + 2], np.log(p[j - 1 : j + 2]), 2)
    assert abs(-c1 / (2 * c2)) < 0.02  # peak within 5 % of R_opt = 1 / (C_p omega)


def test_bare_beam_harvests_nothing_and_rigid_tail_does_not_deform():
    s = pt.simulate(CFG.replace(piezo=False), 6.7, 8.0, 2e4, cycles=6).summary()
    assert s["voltage_amplitude_v"] == 0.0 and s["harvested_power_w"] == 0.0
    assert s["te_slope_amplitude_rad"] > 0.0
    r = pt.simulate(CFG.replace(rigid=True), 6.7, 8.0, 2e4, cycles=4)
    assert r.q.shape[1] == 0 and not np.any(r.tip_slope)
    assert r.summary()["tip_amplitude_ratio"] == pytest.approx(1.0, rel=1e-3)


def test_results_export_to_csv_with_units(tmp_path):
    res = pt.simulate(CFG, 6.7, 8.0, 2e4, cycles=4)
    path = res.to_csv(tmp_path / "run.csv")
    header = path.read_text().splitlines()[0].split(",")
    assert header[0] == "time_s" and "voltage_v" in header and "tip_slope_rad" in header
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_allclose(data[:, header.index("voltage_v")], res.voltage)
    import json

    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["config"]["chord_m"] == 0.09 and "summary" in meta


BAD_ARGS = [
    ("frequency_hz", -1.0),
    ("frequency_hz", 0.0),
    ("frequency_hz", math.nan),
    ("frequency_hz", 1e3),
    ("pitch_amplitude_deg", 0.0),
    ("pitch_amplitude_deg", 45.0),
    ("pitch_amplitude_deg", math.inf),
    ("load_resistance_ohm", 0.0),
    ("load_resistance_ohm", -5.0),
    ("load_resistance_ohm", math.nan),
    ("cycles", 0),
    ("cycles", 2.5),
    ("average_cycles", 0),
    ("average_cycles", 99),
    ("ramp_cycles", -1.0),
    ("ramp_cycles", 9.5),
    ("fluid", "navier-stokes"),
    ("dt", 0.0),
    ("dt", 1.0),
    ("dt", math.nan),
]


@pytest.mark.parametrize(("name", "value"), BAD_ARGS)
def test_bad_arguments_raise_naming_the_argument(name, value):
    kwargs = {"frequency_hz": 6.7, "pitch_amplitude_deg": 8.0, "load_resistance_ohm": 2e4, "cycles": 10}
    kwargs[name] = value
    with pytest.raises(ValueError, match=name):
        pt.simulate(CFG, **kwargs)


def test_config_must_be_a_tail_config():
    with pytest.raises(ValueError, match="config"):
        pt.simulate({"chord_m": 0.09}, 6.7)  # type: ignore[arg-type]


def test_fast_fidelity_is_dispatched_and_validated():
    s = pt.simulate(CFG, 3.0, 1.0, 2e4, cycles=6, fluid="uvlm", fidelity="fast")
    assert s.fidelity == "fast" and s.metadata()["fidelity"] == "fast"
    assert s.summary()["thrust_n"] > 0
    with pytest.raises(ValueError, match="fidelity"):
        pt.simulate(CFG, 3.0, fidelity="cfd")
    with pytest.raises(ValueError, match="fidelity"):
        pt.simulate(CFG, 3.0, fluid="none", fidelity="fast")
