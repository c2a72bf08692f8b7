"""Validated configuration of the piezoelectric tail (the paper's Table 1).

Everything physical in piezotail is derived from one frozen :class:`TailConfig`. Its defaults are
the unimorph tail of the paper (substrate + PZT layer over the whole beam, Table 1, section 3);
``TailConfig(piezo=False)`` is the paper's "bare beam" (substrate only, no circuit).

Derived quantities (eqs. 7, 12, 13, 18, 19, 24, 30) are properties with their units in the name or
docstring. Every field has a physical range (:data:`FIELD_RANGES`, the reason for each bound in the
:class:`TailConfig` docstring); invalid values raise :class:`ValueError` at construction, naming the
field and its valid range. NumPy scalars are accepted and stored as Python numbers.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = [
    "TailConfig",
    "PAPER_EI_N_M2",
    "DEFAULT_RHO_INFINITY",
    "EPSILON_0_F_M",
    "FIELD_RANGES",
    "FieldRange",
    "MAX_PANELS",
]

#: Bending stiffness quoted in the paper's text (section 3). It is eq. 18 evaluated about the
#: geometric mid-thickness; eqs. 12-18 about the neutral axis give 0.0411 N m^2 (see docs/model.md).
PAPER_EI_N_M2 = 0.044

#: Vacuum permittivity (F/m, CODATA 2018): no material has a relative permittivity below 1.
EPSILON_0_F_M = 8.8541878128e-12

#: Most vortex-ring panels n_chordwise * n_spanwise (K). The lattice solvers hold dense K x K
#: influence matrices and, per wake row (3 chords of wake at the paper's time step is
#: 3 (4 N_x + 1) rows), K x N_y wake operators: ~192 K^2 bytes, 1.2 GB at K = 2500, 77 GB at the
#: 100 x 200 lattice the per-direction limits alone would allow.
MAX_PANELS = 2500


@dataclass(frozen=True)
class FieldRange:
    """The interval a real field of :class:`TailConfig` must lie in (``unit`` for the messages)."""

    lo: float
    hi: float
    unit: str = ""
    lo_open: bool = False
    hi_open: bool = False

    def __contains__(self, v: object) -> bool:
        if not isinstance(v, float):
            return False
        above = v > self.lo if self.lo_open else v >= self.lo
        below = v < self.hi if self.hi_open else v <= self.hi
        return above and below

    def __str__(self) -> str:
        text = f"{'(' if self.lo_open else '['}{self.lo:.6g}, {self.hi:.6g}{')' if self.hi_open else ']'}"
        return f"{text} {self.unit}" if self.unit else text


#: The physical range of every real field with fixed bounds; the reason for each bound is in the
#: :class:`TailConfig` docstring. (The electrode coverage is bounded by the chord, the integer and
#: boolean fields are checked on their own.)
FIELD_RANGES: Mapping[str, FieldRange] = MappingProxyType(
    {
        "chord_m": FieldRange(1e-3, 5.0, "m"),
        "span_m": FieldRange(1e-3, 10.0, "m"),
        "substrate_thickness_m": FieldRange(1e-6, 0.02, "m"),
        "piezo_thickness_m": FieldRange(1e-7, 0.01, "m"),
        "substrate_density_kg_m3": FieldRange(1.0, 25_000.0, "kg/m^3"),
        "piezo_density_kg_m3": FieldRange(1.0, 25_000.0, "kg/m^3"),
        "substrate_modulus_pa": FieldRange(1e3, 1.2e12, "Pa"),
        "piezo_modulus_pa": FieldRange(1e3, 1.2e12, "Pa"),
        "d31": FieldRange(-5e-9, 0.0, "m/V", hi_open=True),
        "e31": FieldRange(-50.0, 0.0, "C/m^2", hi_open=True),
        "permittivity_33s": FieldRange(EPSILON_0_F_M, 5e-7, "F/m"),
        "freestream_speed_m_s": FieldRange(1e-3, 50.0, "m/s"),
        "fluid_density": FieldRange(1e-3, 25_000.0, "kg/m^3"),
        "bending_stiffness_override_n_m2": FieldRange(0.0, 1e8, "N m^2", lo_open=True),
        "damping_ratio": FieldRange(0.0, 1.0, hi_open=True),
        "newton_tolerance": FieldRange(0.0, 1e-2, lo_open=True),
        "rho_infinity": FieldRange(0.0, 1.0),
    }
)

#: Integer fields: inclusive ranges.
_INT_RANGES: Mapping[str, tuple[int, int]] = MappingProxyType(
    {
        "n_elements": (1, 200),
        "n_chordwise": (1, 100),
        "n_spanwise": (1, 200),
        "max_newton_iterations": (1, 1000),
    }
)
_BOOL_FIELDS = ("piezo", "rigid")
#: Fields that may be None (= derived from the others).
_OPTIONAL_FIELDS = ("electrode_end_m", "bending_stiffness_override_n_m2")


def _real(name: str, value: Any, expected: str) -> float:
    """``value`` as a Python float: Python and NumPy reals (ints included), never bool, str, complex."""
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
    if not ok:
        raise ValueError(
            f"{name} must be a real number in {expected}, got {value!r} ({type(value).__name__})"
        )
    try:
        v = float(value)
    except OverflowError:  # a Python int beyond the float range
        v = math.inf
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, in {expected}, got {value!r}")
    return v


def _check_real(name: str, value: Any) -> float:
    rng = FIELD_RANGES[name]
    v = _real(name, value, str(rng))
    if v not in rng:
        raise ValueError(f"{name} must be in {rng}, got {value!r}")
    return v


def _check_int(name: str, value: Any) -> int:
    lo, hi = _INT_RANGES[name]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    if not lo <= int(value) <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return int(value)


def _check_bool(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


#: Default spectral radius at infinity of the generalized-alpha time integration
#: (TailConfig.rho_infinity; the study is in docs/validation.md, "Numerical damping").
DEFAULT_RHO_INFINITY = 0.9


@dataclass(frozen=True)
class TailConfig:
    """Geometry, materials, flow and discretisation of the unimorph tail.

    Defaults reproduce Table 1 of the paper (AR = 1, mass ratio 45.4). Every field has a physical
    range, given below with the reason for each bound; a value outside it (or of the wrong type)
    raises :class:`ValueError` naming the field and the range. Real fields take Python or NumPy
    reals (``np.float32``, ``np.int64``, ...; stored as Python ``float``), integer fields Python or
    NumPy integers (stored as ``int``); bools, strings and complex numbers are refused.

    :param chord_m: tail length c from root (leading edge) to trailing edge (m), in [0.001, 5] m:
        below a millimetre (larval fish) the Reynolds number U c / nu is ~1 and the inviscid lattice
        has no meaning, and the time step c / (U (4 N_x + 1)) shrinks toward zero; 5 m is above the
        chord of the largest flukes (~2 m, blue whale).
    :param span_m: span b (m), in [0.001, 10] m: a millimetre as for the chord; 10 m is above the
        span of the largest flukes (~7 m). The aspect ratio is b / c.
    :param substrate_thickness_m: substrate thickness h_s (m), in [1e-06, 0.02] m: 1 um is the
        thinnest free-standing foil; 2 cm is the thickest plate still thin next to a metre-scale
        chord (the beam is Euler-Bernoulli, h << c).
    :param piezo_thickness_m: PZT (MFC) layer thickness h_p (m), in [1e-07, 0.01] m: 0.1 um is a
        sputtered film (AlN, ZnO, PZT films are 0.1-2 um); 1 cm is above the thickest monolithic
        piezoceramic plates (a few mm). C~p of eq. 24 goes as 1 / h_p.
    :param substrate_density_kg_m3: substrate density rho_s (kg/m^3), in [1, 25000] kg/m^3: from the
        lightest solids (foams, aerogels, a few kg/m^3) to above the densest element (osmium,
        22,590 kg/m^3).
    :param piezo_density_kg_m3: PZT density rho_p (kg/m^3), in [1, 25000] kg/m^3: as rho_s (real
        piezoelectrics lie between ferroelectret foams, ~300, and lead ceramics, ~8,000).
    :param substrate_modulus_pa: substrate Young's modulus E_s (Pa), in [1000, 1.2e+12] Pa: from the
        softest gels (~1 kPa) to diamond, the stiffest bulk solid (1.05-1.2 TPa).
    :param piezo_modulus_pa: PZT Young's modulus E_p (Pa), in [1000, 1.2e+12] Pa: as E_s (real
        piezoelectrics lie between polymers, ~1 GPa, and AlN, ~340 GPa).
    :param d31: piezoelectric strain constant d_31 (m/V = C/N), in [-5e-09, 0) m/V: negative by the
        poling convention of Table 1; |d31| <= 5000 pC/N is above the strongest piezoelectrics,
        relaxor-PT single crystals (PMN-PT, PZN-PT: ~1,000-3,000 pC/N). Must satisfy e31 = E_p d31.
    :param e31: piezoelectric stress constant e_31 (C/m^2), in [-50, 0) C/m^2: negative as d31;
        |e31| <= 50 C/m^2 is about twice the largest measured (PMN-PT films, e31,f ~ -27 C/m^2;
        PZT ceramics -5 to -7).
    :param permittivity_33s: permittivity at constant strain eps_33^S (F/m), in
        [8.85419e-12, 5e-07] F/m: at least the vacuum permittivity (relative permittivity >= 1);
        5e-7 F/m is a relative permittivity of ~56,000, above relaxor single crystals (~10^4).
    :param freestream_speed_m_s: forward swimming speed U_inf (m/s), in [0.001, 50] m/s: below 1 mm/s
        the flow over a millimetre tail is Stokes flow, and the wake rows per second and the time
        step grow as 1 / U; 50 m/s is above the fastest swimmers (~10-30 m/s burst speeds); a tail
        in water cavitates well below it, and in air the incompressible lattice holds to Mach ~0.15.
    :param fluid_density: fluid density rho (kg/m^3), in [0.001, 25000] kg/m^3: from air at ~50 km
        altitude (below it a gas is no continuum at these scales) to above every liquid (mercury,
        13,534; molten heavy metals, <= ~20,000 kg/m^3).
    :param piezo: True for the unimorph (substrate + PZT on a resistor); False for the bare
        substrate beam (no PZT mass, stiffness or circuit). ``bool`` or ``np.bool_``.
    :param rigid: True for an inextensible rigid plate (no structural degrees of freedom); used to
        validate the hydrodynamics on their own. ``bool`` or ``np.bool_``.
    :param electrode_start_m: start x1 of the electrode coverage (m), remark after eq. 19, in
        [0, chord_m) m: on the beam.
    :param electrode_end_m: end x2 of the electrode coverage (m), in (electrode_start_m, chord_m] m;
        ``None`` = the chord.
    :param bending_stiffness_override_n_m2: replaces EI of eq. 18 when given (N m^2), in
        (0, 1e+08] N m^2: above the eq.-18 EI of the stiffest, widest, thickest section the other
        bounds allow (1.2 TPa, 10 m, 3 cm: ~2.7e7 N m^2); e.g. ``PAPER_EI_N_M2`` (0.044) to compare
        with the paper's quoted figure.
    :param damping_ratio: Rayleigh structural damping ratio, matched at the first two in-vacuo
        short-circuit modes (default 0, as in the paper), in [0, 1): 1 is critical damping, where
        the Rayleigh fit stops being a damping ratio.
    :param n_elements: number of Hermite beam elements along the chord, an integer in [1, 200]
        (converged at 8; 200 is far past convergence, docs/model.md).
    :param n_chordwise: number of vortex-ring panels along the chord (N_x), an integer in [1, 100].
    :param n_spanwise: number of vortex-ring panels along the span (N_y), an integer in [1, 200].
        The lattice, n_chordwise * n_spanwise, has at most ``MAX_PANELS`` (2500) panels: its dense
        influence and wake operators grow as the square of the panel count (1.2 GB at 2500).
    :param newton_tolerance: convergence tolerance epsilon of the strongly coupled step, eq. 51
        (relative change of q between Newton iterations), in (0, 0.01]: a looser tolerance is no
        longer a converged strong coupling.
    :param max_newton_iterations: iteration cap of the strongly coupled step, an integer in
        [1, 1000]; exceeding it raises :class:`piezotail_env.solvers.reference.ConvergenceError`.
    :param rho_infinity: spectral radius at omega dt -> inf of the generalized-alpha time
        integration (Chung & Hulbert 1993), in [0, 1] (the method's range): 1 is the paper's
        average-acceleration Newmark rule (eqs. 41-48, no numerical damping); below 1 the
        unresolved high beam modes are damped by that factor per step, at second order in dt and
        with the least damping of the resolved ones. The default stops the growth of the modes near
        the Nyquist frequency that the trapezoidal rule leaves undamped and the fluid coupling
        destabilises (docs/model.md, "Time integration").
    """

    chord_m: float = 0.090
    span_m: float = 0.090
    substrate_thickness_m: float = 0.49e-3
    piezo_thickness_m: float = 0.16e-3
    substrate_density_kg_m3: float = 2270.0
    piezo_density_kg_m3: float = 5440.0
    substrate_modulus_pa: float = 14.5e9
    piezo_modulus_pa: float = 30.336e9
    d31: float = -170e-12
    e31: float = -5.157
    permittivity_33s: float = 12.653e-9
    freestream_speed_m_s: float = 0.33
    fluid_density: float = 1000.0
    piezo: bool = True
    rigid: bool = False
    electrode_start_m: float = 0.0
    electrode_end_m: float | None = None
    bending_stiffness_override_n_m2: float | None = None
    damping_ratio: float = 0.0
    n_elements: int = 8
    n_chordwise: int = 8
    n_spanwise: int = 10
    newton_tolerance: float = 1e-8
    max_newton_iterations: int = 30
    rho_infinity: float = DEFAULT_RHO_INFINITY

    # ------------------------------------------------------------------ validation
    def __post_init__(self) -> None:
        # each field alone: type and range, stored normalised (Python float / int / bool)
        for name in FIELD_RANGES:
            value = getattr(self, name)
            if value is None and name in _OPTIONAL_FIELDS:
                continue
            object.__setattr__(self, name, _check_real(name, value))
        for name in _INT_RANGES:
            object.__setattr__(self, name, _check_int(name, getattr(self, name)))
        for name in _BOOL_FIELDS:
            object.__setattr__(self, name, _check_bool(name, getattr(self, name)))
        self._check_consistency()

    def _check_consistency(self) -> None:
        """Fields that bound each other; every field is a Python number here."""
        e31_from_d31 = self.piezo_modulus_pa * self.d31
        if abs(self.e31 - e31_from_d31) > 1e-3 * abs(e31_from_d31):
            raise ValueError(
                f"e31 must equal piezo_modulus_pa * d31 = {e31_from_d31:.6g} C/m^2 (eq. 19) to "
                f"within 0.1 %, got e31 = {self.e31!r}; change d31 and e31 together"
            )
        panels = self.n_chordwise * self.n_spanwise
        if panels > MAX_PANELS:
            raise ValueError(
                f"n_chordwise * n_spanwise must be at most MAX_PANELS = {MAX_PANELS} panels (dense lattice "
                f"operators grow as its square), got {self.n_chordwise} * {self.n_spanwise} = {panels}"
            )
        chord = f"[0, chord_m) = [0, {self.chord_m:g}) m"
        x1 = _real("electrode_start_m", self.electrode_start_m, chord)
        if not 0.0 <= x1 < self.chord_m:
            raise ValueError(f"electrode_start_m must be in {chord}, got {self.electrode_start_m!r}")
        object.__setattr__(self, "electrode_start_m", x1)
        if self.electrode_end_m is not None:
            cover = f"(electrode_start_m, chord_m] = ({x1:g}, {self.chord_m:g}] m"
            x2 = _real("electrode_end_m", self.electrode_end_m, cover)
            if not x1 < x2 <= self.chord_m:
                raise ValueError(f"electrode_end_m must be in {cover}, got {self.electrode_end_m!r}")
            object.__setattr__(self, "electrode_end_m", x2)

    def replace(self, **changes: Any) -> TailConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Field values as a JSON-serialisable dict."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    # ------------------------------------------------------------------ geometry
    @property
    def aspect_ratio(self) -> float:
        """b / c (-)."""
        return self.span_m / self.chord_m

    @property
    def electrode_x1_m(self) -> float:
        """Electrode start x1 (m)."""
        return float(self.electrode_start_m)

    @property
    def electrode_x2_m(self) -> float:
        """Electrode end x2 (m)."""
        return float(self.chord_m if self.electrode_end_m is None else self.electrode_end_m)

    # ------------------------------------------------------------------ section (eqs. 7, 12-19)
    @property
    def mass_per_length_kg_m(self) -> float:
        """m = (rho_s h_s + rho_p h_p) b (kg/m), eq. 7; substrate only when ``piezo=False``."""
        m = self.substrate_density_kg_m3 * self.substrate_thickness_m
        if self.piezo:
            m += self.piezo_density_kg_m3 * self.piezo_thickness_m
        return m * self.span_m

    @property
    def neutral_axis_m(self) -> float:
        """Distance h-bar from the substrate bottom to the neutral axis (m), eq. 12."""
        hs, hp = self.substrate_thickness_m, self.piezo_thickness_m
        if not self.piezo:
            return 0.5 * hs
        ep, es = self.piezo_modulus_pa, self.substrate_modulus_pa
        return 0.5 * hs + (hp + hs) * ep * hp / (2.0 * (ep * hp + es * hs))

    @property
    def layer_positions_m(self) -> tuple[float, float, float]:
        """(h_a, h_b, h_c): substrate bottom, substrate top, PZT top from the neutral axis (m),
        eq. 13."""
        hbar = self.neutral_axis_m
        hs, hp = self.substrate_thickness_m, self.piezo_thickness_m
        return -hbar, hs - hbar, hs + hp - hbar

    @property
    def bending_stiffness_eq18_n_m2(self) -> float:
        """EI of eq. 18 about the neutral axis of eq. 12 (N m^2); 0.0411 for Table 1."""
        ha, hb, hc = self.layer_positions_m
        b = self.span_m
        ei = self.substrate_modulus_pa * b * (hb**3 - ha**3) / 3.0
        if self.piezo:
            ei += self.piezo_modulus_pa * b * (hc**3 - hb**3) / 3.0
        return ei

    @property
    def bending_stiffness_n_m2(self) -> float:
        """EI used by the solver (N m^2): the override if given, else eq. 18."""
        if self.bending_stiffness_override_n_m2 is not None:
            return float(self.bending_stiffness_override_n_m2)
        return self.bending_stiffness_eq18_n_m2

    @property
    def coupling_n_m_per_v(self) -> float:
        """Electromechanical coupling Theta = -e31 b (h_b + h_c) / 2 (N m/V), eq. 19; 0 if bare."""
        if not self.piezo:
            return 0.0
        _, hb, hc = self.layer_positions_m
        return -self.e31 * self.span_m * (hb + hc) / 2.0

    @property
    def capacitance_f(self) -> float:
        """C~p = eps33^S b (x2 - x1) / h_p (F), eq. 24 over the electrode coverage; 0 if bare."""
        if not self.piezo:
            return 0.0
        length = self.electrode_x2_m - self.electrode_x1_m
        return self.permittivity_33s * self.span_m * length / self.piezo_thickness_m

    @property
    def mass_ratio(self) -> float:
        """Fluid-to-structure mass ratio rho b c / m (-); 45.4 for Table 1 (section 3)."""
        return self.fluid_density * self.span_m * self.chord_m / self.mass_per_length_kg_m

    # ------------------------------------------------------------------ flow and time
    def reduced_frequency(self, frequency_hz: float) -> float:
        """k = omega c / (2 U_inf) (-)."""
        return 2.0 * math.pi * frequency_hz * self.chord_m / (2.0 * self.freestream_speed_m_s)

    def frequency_hz(self, reduced_frequency: float) -> float:
        """Pitch frequency (Hz) of a reduced frequency k."""
        return reduced_frequency * 2.0 * self.freestream_speed_m_s / (2.0 * math.pi * self.chord_m)

    @property
    def paper_time_step_s(self) -> float:
        """The paper's rule U_inf dt / c = 1 / (4 N_x + 1) (s) (printed with c and U swapped)."""
        return self.chord_m / (self.freestream_speed_m_s * (4 * self.n_chordwise + 1))

    # ------------------------------------------------------------------ harvester (eq. 30)
    def optimal_resistance_ohm(self, frequency_hz: float) -> float:
        """R_opt = 1 / (C~p omega) (Ohm), eq. 30."""
        if not self.piezo:
            raise ValueError("optimal_resistance_ohm needs piezo=True (the bare beam has no circuit)")
        return 1.0 / (self.capacitance_f * 2.0 * math.pi * frequency_hz)

    def max_power_w(self, frequency_hz: float, te_slope_amplitude_rad: float) -> float:
        """P_max = Theta^2 omega |q_c|^2 / (4 C~p) (W), eq. 30, at R = R_opt.

        Written for full electrode coverage (x1 = 0, x2 = c): the slope difference across the
        electrodes is then the trailing-edge slope.
        """
        if not self.piezo:
            return 0.0
        omega = 2.0 * math.pi * frequency_hz
        return self.coupling_n_m_per_v**2 * omega * te_slope_amplitude_rad**2 / (4.0 * self.capacitance_f)
