"""TailConfig: Table 1 defaults, derived quantities (eqs. 7, 12-19, 24, 30) and validation."""

import dataclasses
import math

import numpy as np
import pytest

from piezotail_env import PAPER_EI_N_M2, TailConfig


def test_defaults_are_table_1():
    c = TailConfig()
    assert (c.chord_m, c.span_m) == (0.090, 0.090)
    assert c.freestream_speed_m_s == 0.33 and c.fluid_density == 1000.0
    assert (c.substrate_density_kg_m3, c.piezo_density_kg_m3) == (2270.0, 5440.0)
    assert (c.substrate_modulus_pa, c.piezo_modulus_pa) == (14.5e9, 30.336e9)
    assert (c.substrate_thickness_m, c.piezo_thickness_m) == (0.49e-3, 0.16e-3)
    assert (c.d31, c.e31, c.permittivity_33s) == (-170e-12, -5.157, 12.653e-9)
    assert c.piezo and not c.rigid
    assert (c.n_elements, c.n_chordwise, c.n_spanwise) == (8, 8, 10)
    assert c.damping_ratio == 0.0


def test_derived_numbers_of_the_paper():
    c = TailConfig()
    assert c.mass_per_length_kg_m == pytest.approx(0.178443, rel=1e-6)  # eq. 7
    assert c.mass_ratio == pytest.approx(45.4, abs=0.01)  # section 3
    assert c.bending_stiffness_n_m2 == pytest.approx(0.04114, rel=1e-3)  # eq. 18 about eq. 12
    assert c.coupling_n_m_per_v == pytest.approx(8.96e-5, rel=1e-3)  # eq. 19
    assert c.capacitance_f == pytest.approx(0.6406e-6, rel=1e-3)  # eq. 24
    assert c.optimal_resistance_ohm(2.0) == pytest.approx(124.2e3, rel=1e-3)  # eq. 30
    assert c.optimal_resistance_ohm(13.0) == pytest.approx(19.11e3, rel=1e-3)
    assert c.freestream_speed_m_s * c.paper_time_step_s / c.chord_m == pytest.approx(1 / 33)
    assert c.reduced_frequency(13.0) == pytest.approx(11.14, abs=0.01)  # paper writes 11.27
    assert c.reduced_frequency(2.0) == pytest.approx(1.71, abs=0.01)
    assert c.frequency_hz(c.reduced_frequency(6.7)) == pytest.approx(6.7)
    bare = TailConfig(piezo=False)
    assert bare.bending_stiffness_n_m2 == pytest.approx(12.8e-3, rel=2e-3)  # section 3
    assert bare.mass_ratio == pytest.approx(81, abs=0.5)
    assert bare.coupling_n_m_per_v == 0.0 and bare.capacitance_f == 0.0


def test_neutral_axis_and_ei_against_a_transformed_section_integral():
    """Independent check of eqs. 12-18: integrate E(z) over the thickness numerically."""
    c = TailConfig()
    hs, hp = c.substrate_thickness_m, c.piezo_thickness_m
    z = np.linspace(0.0, hs + hp, 650_001)
    e = np.where(z < hs, c.substrate_modulus_pa, c.piezo_modulus_pa)
    zbar = np.trapezoid(e * z, z) / np.trapezoid(e, z)
    assert c.neutral_axis_m == pytest.approx(zbar, rel=1e-5)
    ei = c.span_m * np.trapezoid(e * (z - zbar) ** 2, z)
    assert c.bending_stiffness_n_m2 == pytest.approx(ei, rel=1e-5)
    # the paper's quoted 0.044 is eq. 18 taken about the geometric mid-thickness (erratum)
    ei_mid = c.span_m * np.trapezoid(e * (z - 0.5 * (hs + hp)) ** 2, z)
    assert ei_mid == pytest.approx(PAPER_EI_N_M2, rel=0.01)


def test_coupling_both_forms_of_eq_19_agree():
    c = TailConfig()
    _, hb, hc = c.layer_positions_m
    theta_d31 = -c.piezo_modulus_pa * c.span_m * c.d31 * (hc**2 - hb**2) / (2 * c.piezo_thickness_m)
    assert c.coupling_n_m_per_v == pytest.approx(theta_d31, rel=1e-3)


def test_overrides_and_electrode_coverage():
    c = TailConfig(bending_stiffness_override_n_m2=PAPER_EI_N_M2)
    assert c.bending_stiffness_n_m2 == PAPER_EI_N_M2
    assert c.bending_stiffness_eq18_n_m2 == pytest.approx(0.04114, rel=1e-3)
    half = TailConfig(electrode_start_m=0.0, electrode_end_m=0.045)
    assert half.capacitance_f == pytest.approx(0.5 * TailConfig().capacitance_f)
    assert half.electrode_x2_m == 0.045


def test_frozen_and_replace_revalidates():
    c = TailConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.chord_m = 1.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="span_m"):
        c.replace(span_m=-1.0)
    assert c.replace(span_m=0.18).aspect_ratio == pytest.approx(2.0)
    assert TailConfig(**c.to_dict()) == c


POSITIVE_FIELDS = [
    "chord_m",
    "span_m",
    "substrate_thickness_m",
    "piezo_thickness_m",
    "substrate_density_kg_m3",
    "piezo_density_kg_m3",
    "substrate_modulus_pa",
    "piezo_modulus_pa",
    "permittivity_33s",
    "freestream_speed_m_s",
    "fluid_density",
]

BAD_VALUES = [
    *[(f, v) for f in POSITIVE_FIELDS for v in (0.0, -1.0, math.nan, math.inf, "1", None)],
    ("d31", 170e-12),
    ("d31", math.nan),
    ("e31", 5.157),
    ("e31", -4.0),  # inconsistent with E_p d31
    ("piezo", 1),
    ("rigid", "yes"),
    ("electrode_start_m", -0.01),
    ("electrode_start_m", 0.09),
    ("electrode_start_m", math.nan),
    ("electrode_end_m", 0.0),
    ("electrode_end_m", 0.1),
    ("electrode_end_m", math.inf),
    ("bending_stiffness_override_n_m2", 0.0),
    ("bending_stiffness_override_n_m2", -0.04),
    ("bending_stiffness_override_n_m2", math.nan),
    ("damping_ratio", -0.01),
    ("damping_ratio", 1.0),
    ("damping_ratio", math.nan),
    ("n_elements", 0),
    ("n_elements", 2.0),
    ("n_elements", True),
    ("n_chordwise", 0),
    ("n_chordwise", 1000),
    ("n_spanwise", -3),
    ("n_spanwise", 3.5),
    ("newton_tolerance", 0.0),
    ("newton_tolerance", 0.5),
    ("newton_tolerance", math.nan),
    ("max_newton_iterations", 0),
    ("max_newton_iterations", 2.0),
    ("rho_infinity", -0.1),
    ("rho_infinity", 1.5),
    ("rho_infinity", float("nan")),
]


def test_every_field_is_covered_by_the_bad_value_table():
    covered = {f for f, _ in BAD_VALUES}
    assert covered == {f.name for f in dataclasses.fields(TailConfig)}


@pytest.mark.parametrize(("name", "value"), BAD_VALUES)
def test_bad_values_raise_naming_the_field(name, value):
    with pytest.raises(ValueError, match=name):
        TailConfig(**{name: value})


def test_bare_beam_has_no_optimal_resistance():
    with pytest.raises(ValueError, match="piezo"):
        TailConfig(piezo=False).optimal_resistance_ohm(2.0)
