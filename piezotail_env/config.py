"""Validated configuration of the piezoelectric tail (the paper's Table 1).

Everything physical in piezotail is derived from one frozen :class:`TailConfig`. Its defaults are
the unimorph tail of the paper (substrate + PZT layer over the whole beam, Table 1, section 3);
``TailConfig(piezo=False)`` is the paper's "bare beam" (substrate only, no circuit).

Derived quantities (eqs. 7, 12, 13, 18, 19, 24, 30) are properties with their units in the name or
docstring. Invalid values raise :class:`ValueError` at construction, naming the field and its valid
range.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any

__all__ = ["TailConfig", "PAPER_EI_N_M2", "DEFAULT_RHO_INFINITY"]

#: Bending stiffness quoted in the paper's text (section 3). It is eq. 18 evaluated about the
#: geometric mid-thickness; eqs. 12-18 about the neutral axis give 0.0411 N m^2 (see docs/model.md).
PAPER_EI_N_M2 = 0.044


def _check_finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def _check_positive(name: str, value: Any, upper: float = math.inf) -> None:
    v = _check_finite(name, value)
    if not (0.0 < v <= upper):
        bound = f"(0, {upper:g}]" if math.isfinite(upper) else "(0, inf)"
        raise ValueError(f"{name} must be in {bound}, got {value!r}")


def _check_negative(name: str, value: Any) -> None:
    v = _check_finite(name, value)
    if not v < 0.0:
        raise ValueError(
            f"{name} must be negative (poling convention of Table 1: d31, e31 < 0), got {value!r}"
        )


def _check_int(name: str, value: Any, lo: int, hi: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    if not lo <= value <= hi:
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")


def _check_bool(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise ValueError(f"{name} must be True or False, got {value!r}")


#: Default spectral radius at infinity of the generalized-alpha time integration
#: (TailConfig.rho_infinity; the study is in docs/validation.md, "Numerical damping").
DEFAULT_RHO_INFINITY = 0.9


@dataclass(frozen=True)
class TailConfig:
    """Geometry, materials, flow and discretisation of the unimorph tail.

    Defaults reproduce Table 1 of the paper (AR = 1, mass ratio 45.4).

    :param chord_m: tail length c from root (leading edge) to trailing edge (m).
    :param span_m: span b (m); the aspect ratio is b / c.
    :param substrate_thickness_m: substrate thickness h_s (m).
    :param piezo_thickness_m: PZT (MFC) layer thickness h_p (m).
    :param substrate_density_kg_m3: substrate density rho_s (kg/m^3).
    :param piezo_density_kg_m3: PZT density rho_p (kg/m^3).
    :param substrate_modulus_pa: substrate Young's modulus E_s (Pa).
    :param piezo_modulus_pa: PZT Young's modulus E_p (Pa).
    :param d31: piezoelectric strain constant d_31 (m/V = C/N); must satisfy e31 = E_p d31.
    :param e31: piezoelectric stress constant e_31 (C/m^2).
    :param permittivity_33s: permittivity at constant strain eps_33^S (F/m).
    :param freestream_speed_m_s: forward swimming speed U_inf (m/s).
    :param fluid_density: fluid density rho (kg/m^3).
    :param piezo: True for the unimorph (substrate + PZT on a resistor); False for the bare
        substrate beam (no PZT mass, stiffness or circuit).
    :param rigid: True for an inextensible rigid plate (no structural degrees of freedom); used to
        validate the hydrodynamics on their own.
    :param electrode_start_m: start x1 of the electrode coverage (m), remark after eq. 19.
    :param electrode_end_m: end x2 of the electrode coverage (m); ``None`` = the chord.
    :param bending_stiffness_override_n_m2: replaces EI of eq. 18 when given (N m^2); e.g.
        ``PAPER_EI_N_M2`` (0.044) to compare with the paper's quoted figure.
    :param damping_ratio: Rayleigh structural damping ratio, matched at the first two in-vacuo
        short-circuit modes (default 0, as in the paper).
    :param n_elements: number of Hermite beam elements along the chord.
    :param n_chordwise: number of vortex-ring panels along the chord (N_x).
    :param n_spanwise: number of vortex-ring panels along the span (N_y).
    :param newton_tolerance: convergence tolerance epsilon of the strongly coupled step, eq. 51
        (relative change of q between Newton iterations).
    :param max_newton_iterations: iteration cap of the strongly coupled step; exceeding it raises
        :class:`piezotail_env.solvers.reference.ConvergenceError`.
    :param rho_infinity: spectral radius at omega dt -> inf of the generalized-alpha time
        integration (Chung & Hulbert 1993), in [0, 1]: 1 is the paper's average-acceleration
        Newmark rule (eqs. 41-48, no numerical damping); below 1 the unresolved high beam modes
        are damped by that factor per step, at second order in dt and with the least damping of
        the resolved ones. The default stops the growth of the modes near the Nyquist frequency
        that the trapezoidal rule leaves undamped and the fluid coupling destabilises
        (docs/model.md, "Time integration").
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
        for name in (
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
        ):
            _check_positive(name, getattr(self, name))
        _check_negative("d31", self.d31)
        _check_negative("e31", self.e31)
        e31_from_d31 = self.piezo_modulus_pa * self.d31
        if abs(self.e31 - e31_from_d31) > 1e-3 * abs(e31_from_d31):
            raise ValueError(
                f"e31 must equal piezo_modulus_pa * d31 = {e31_from_d31:.6g} C/m^2 (eq. 19) to "
                f"within 0.1 %, got e31 = {self.e31!r}; change d31 and e31 together"
            )
        for name in ("piezo", "rigid"):
            _check_bool(name, getattr(self, name))
        _check_int("n_elements", self.n_elements, 1, 200)
        _check_int("n_chordwise", self.n_chordwise, 1, 100)
        _check_int("n_spanwise", self.n_spanwise, 1, 200)
        _check_positive("newton_tolerance", self.newton_tolerance, upper=1e-2)
        _check_int("max_newton_iterations", self.max_newton_iterations, 1, 1000)
        rho_inf = _check_finite("rho_infinity", self.rho_infinity)
        if not 0.0 <= rho_inf <= 1.0:
            raise ValueError(
                f"rho_infinity must be in [0, 1] (1 = the paper's Newmark rule), got {self.rho_infinity!r}"
            )
        x1 = _check_finite("electrode_start_m", self.electrode_start_m)
        if not 0.0 <= x1 < self.chord_m:
            raise ValueError(
                f"electrode_start_m must be in [0, chord_m) = [0, {self.chord_m:g}) m, got {x1!r}"
            )
        if self.electrode_end_m is not None:
            x2 = _check_finite("electrode_end_m", self.electrode_end_m)
            if not x1 < x2 <= self.chord_m:
                raise ValueError(
                    f"electrode_end_m must be in (electrode_start_m, chord_m] = "
                    f"({x1:g}, {self.chord_m:g}] m, got {x2!r}"
                )
        if self.bending_stiffness_override_n_m2 is not None:
            _check_positive("bending_stiffness_override_n_m2", self.bending_stiffness_override_n_m2)
        z = _check_finite("damping_ratio", self.damping_ratio)
        if not 0.0 <= z < 1.0:
            raise ValueError(f"damping_ratio must be in [0, 1), got {self.damping_ratio!r}")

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
