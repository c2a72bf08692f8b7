"""TailConfig: Table 1 defaults, derived quantities (eqs. 7, 12-19, 24, 30) and validation."""

import dataclasses
import json
import math
import re

import numpy as np
import pytest

from piezotail_env import PAPER_EI_N_M2, TailConfig
from piezotail_env.config import FIELD_RANGES, MAX_PANELS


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

#: Just outside each field's physical range (issue 17 item 5: there were no upper bounds; chord_m=1e300
#: overflowed in simulate, freestream_speed_m_s=1e300 asked for an array too large, fluid_density=1e300
#: gave a NaN summary with the fast model).
OUT_OF_RANGE = [
    ("chord_m", 5.01),
    ("chord_m", 1e300),
    ("chord_m", 0.99e-3),
    ("chord_m", 1e-30),
    ("span_m", 10.01),
    ("span_m", 0.99e-3),
    ("substrate_thickness_m", 0.0201),
    ("substrate_thickness_m", 0.99e-6),
    ("piezo_thickness_m", 0.0101),
    ("piezo_thickness_m", 0.99e-7),
    ("substrate_density_kg_m3", 25_001.0),
    ("substrate_density_kg_m3", 0.99),
    ("piezo_density_kg_m3", 25_001.0),
    ("piezo_density_kg_m3", 0.99),
    ("substrate_modulus_pa", 1.21e12),
    ("substrate_modulus_pa", 999.0),
    ("piezo_modulus_pa", 1.21e12),
    ("piezo_modulus_pa", 999.0),
    ("d31", -5.01e-9),
    ("d31", 0.0),
    ("e31", -50.1),
    ("e31", 0.0),
    ("permittivity_33s", 5.01e-7),
    ("permittivity_33s", 8.8e-12),  # below the vacuum permittivity
    ("freestream_speed_m_s", 50.1),
    ("freestream_speed_m_s", 1e300),
    ("freestream_speed_m_s", 0.99e-3),
    ("fluid_density", 25_001.0),
    ("fluid_density", 1e300),
    ("fluid_density", 0.99e-3),
    ("bending_stiffness_override_n_m2", 1.01e8),
    ("damping_ratio", 1.01),
    ("n_elements", 201),
    ("n_chordwise", 101),
    ("n_spanwise", 201),
    ("newton_tolerance", 0.0101),
    ("max_newton_iterations", 1001),
    ("rho_infinity", 1.01),
    ("electrode_start_m", 0.0901),
    ("electrode_end_m", 0.0901),
]

#: Not real numbers, or not integers: bools (Python and NumPy), strings, complex, huge ints.
BAD_TYPES = [
    ("chord_m", True),
    ("chord_m", np.bool_(True)),
    ("chord_m", 0.09 + 0j),
    ("chord_m", np.complex128(0.09)),
    ("chord_m", np.str_("0.09")),
    ("chord_m", 10**400),  # float() overflows: a ValueError, not an OverflowError
    ("span_m", np.array([0.09])),
    ("fluid_density", np.True_),
    ("fluid_density", np.float64("nan")),
    ("freestream_speed_m_s", np.float32("inf")),
    ("d31", np.bool_(False)),
    ("electrode_end_m", "0.05"),
    ("electrode_start_m", np.bool_(False)),
    ("bending_stiffness_override_n_m2", 1 + 0j),
    ("damping_ratio", False),
    ("rho_infinity", True),
    ("n_elements", np.bool_(True)),
    ("n_elements", np.float64(8.0)),
    ("n_elements", np.str_("8")),
    ("n_chordwise", np.int64(101)),
    ("max_newton_iterations", 30 + 0j),
    ("piezo", np.int64(1)),
    ("rigid", 0.0),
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
    *OUT_OF_RANGE,
    *BAD_TYPES,
]


def test_every_field_is_covered_by_the_bad_value_table():
    covered = {f for f, _ in BAD_VALUES}
    assert covered == {f.name for f in dataclasses.fields(TailConfig)}


INT_RANGES = {
    "n_elements": (1, 200),
    "n_chordwise": (1, 100),
    "n_spanwise": (1, 200),
    "max_newton_iterations": (1, 1000),
}


def test_every_bounded_field_has_a_just_above_its_upper_bound_case():
    """Each range's upper end (the chord for the electrodes) has an OUT_OF_RANGE entry just past it."""
    hi = {name: rng.hi for name, rng in FIELD_RANGES.items()}
    hi |= {name: r[1] for name, r in INT_RANGES.items()}
    hi |= {"electrode_start_m": TailConfig().chord_m, "electrode_end_m": TailConfig().chord_m}
    for name, upper in hi.items():
        above = [v for f, v in OUT_OF_RANGE if f == name and v >= upper]
        assert above, f"{name}: no value at or above its upper bound {upper:g}"
        assert min(above) <= (upper + 0.02 * abs(upper) if upper else 0.0), f"{name}: not just above"


@pytest.mark.parametrize(("name", "value"), BAD_VALUES)
def test_bad_values_raise_naming_the_field(name, value):
    with pytest.raises(ValueError, match=rf"^{re.escape(name)} "):
        TailConfig(**{name: value})


@pytest.mark.parametrize(("name", "value"), OUT_OF_RANGE)
def test_out_of_range_message_names_the_range(name, value):
    with pytest.raises(ValueError) as info:
        TailConfig(**{name: value})
    message = str(info.value)
    assert message.startswith(f"{name} must be")
    if name in FIELD_RANGES:
        assert f"in {FIELD_RANGES[name]}, got {value!r}" in message
    assert "[" in message or "(" in message


def test_message_format():
    with pytest.raises(ValueError, match=re.escape("chord_m must be in [0.001, 5] m, got 1e+300")):
        TailConfig(chord_m=1e300)
    with pytest.raises(
        ValueError, match=re.escape("fluid_density must be in [0.001, 25000] kg/m^3, got 1e+300")
    ):
        TailConfig(fluid_density=1e300)


def test_range_ends_are_accepted():
    """The closed end of every range is valid, and the neighbour of every open end."""
    piezo_triple = ("d31", "e31", "piezo_modulus_pa")  # bound together by eq. 19, checked below
    for name, rng in FIELD_RANGES.items():
        if name in piezo_triple:
            continue
        lo = float(np.nextafter(rng.lo, rng.hi)) if rng.lo_open else rng.lo
        hi = float(np.nextafter(rng.hi, rng.lo)) if rng.hi_open else rng.hi
        for value in (lo, hi):
            assert getattr(TailConfig(**{name: value}), name) == value
    for e_p, d31 in ((1e10, -5e-9), (1.2e12, -4e-11), (1e3, -5e-9), (30.336e9, -1e-15)):
        TailConfig(piezo_modulus_pa=e_p, d31=d31, e31=e_p * d31)
    TailConfig(piezo_modulus_pa=1e10, d31=-5e-9, e31=-50.0)  # both piezoelectric constants at their ends
    for name, (lo, hi) in INT_RANGES.items():
        TailConfig(**{name: lo})
        TailConfig(**{name: hi, **({"n_spanwise": 25} if name == "n_chordwise" else {"n_chordwise": 12})})
    TailConfig(electrode_start_m=0.0899, electrode_end_m=0.09)


def test_lattice_size_is_bounded_by_its_memory():
    assert MAX_PANELS == 2500
    TailConfig(n_chordwise=50, n_spanwise=50)
    TailConfig(n_chordwise=100, n_spanwise=25)
    with pytest.raises(ValueError, match=r"n_chordwise \* n_spanwise must be at most .*2500.* = 2550"):
        TailConfig(n_chordwise=50, n_spanwise=51)
    with pytest.raises(ValueError, match="n_chordwise \\* n_spanwise"):
        TailConfig(n_chordwise=100, n_spanwise=200)  # each alone in range: 77 GB of operators


def test_docstring_states_every_range():
    doc = " ".join((TailConfig.__doc__ or "").split())
    for name, rng in FIELD_RANGES.items():
        block = doc.split(f":param {name}:")[1].split(":param ")[0]
        assert str(rng) in block, (name, str(rng))
    for name, (lo, hi) in INT_RANGES.items():
        assert f"[{lo}, {hi}]" in doc.split(f":param {name}:")[1].split(":param ")[0], name


NUMPY_SCALARS = [
    ("chord_m", np.float32(0.09)),
    ("span_m", np.float64(0.18)),
    ("substrate_thickness_m", np.float16(0.0005)),
    ("fluid_density", np.int64(1000)),
    ("freestream_speed_m_s", np.float32(0.5)),
    ("permittivity_33s", np.longdouble(12.653e-9)),
    ("substrate_modulus_pa", np.int32(1_000_000_000)),
    ("electrode_start_m", np.float64(0.01)),
    ("electrode_end_m", np.float32(0.045)),
    ("bending_stiffness_override_n_m2", np.float64(PAPER_EI_N_M2)),
    ("damping_ratio", np.float32(0.02)),
    ("newton_tolerance", np.float64(1e-10)),
    ("rho_infinity", np.float64(1.0)),
    ("rho_infinity", np.int8(1)),
    ("n_elements", np.int64(8)),
    ("n_chordwise", np.int32(4)),
    ("n_spanwise", np.uint16(6)),
    ("max_newton_iterations", np.int64(50)),
    ("piezo", np.bool_(False)),
    ("rigid", np.True_),
]


@pytest.mark.parametrize(("name", "value"), NUMPY_SCALARS)
def test_numpy_scalars_are_accepted_and_stored_as_python_numbers(name, value):
    """simulate() takes numpy scalars; TailConfig refused np.float32 and np.int64 (issue 17 item 5)."""
    c = TailConfig(**{name: value})
    stored = getattr(c, name)
    kind = bool if name in ("piezo", "rigid") else (int if name in INT_RANGES else float)
    assert type(stored) is kind
    assert stored == kind(value)
    json.dumps(c.to_dict())  # JSON-serialisable as documented
    assert TailConfig(**c.to_dict()) == c


def test_numpy_scalars_give_the_same_config_as_python_numbers():
    a = TailConfig(
        chord_m=np.float64(0.09), n_elements=np.int64(8), fluid_density=np.int64(1000), piezo=np.True_
    )
    assert a == TailConfig() and hash(a) == hash(TailConfig())
    assert a.to_dict() == TailConfig().to_dict()
    assert TailConfig(d31=np.float32(-170e-12)).d31 == float(np.float32(-170e-12))
    assert TailConfig(fluid_density=1000).to_dict()["fluid_density"] == 1000.0


def test_bare_beam_has_no_optimal_resistance():
    with pytest.raises(ValueError, match="piezo"):
        TailConfig(piezo=False).optimal_resistance_ohm(2.0)
