"""The harvesting circuit: PZT capacitance on a resistive load (section 2.1.2, eqs. 25-37).

Gauss and Ohm's laws give eq. 25 (for electrodes on [x1, x2]; the paper's q_c for full coverage):

    V / R + C~p dV/dt - Theta d/dt [w'(x2) - w'(x1)] = 0.

The time-discrete form is the trapezoidal rule of eq. 35, solved for V^{m+1} in eq. 36 with the
coefficients eta_1, eta_2 of eq. 37. The harmonic relations eqs. 28-30 give the voltage and power
from the trailing-edge slope amplitude.
"""

from __future__ import annotations

import math

__all__ = [
    "circuit_coefficients",
    "voltage_update",
    "voltage_amplitude_v",
    "voltage_rms_v",
    "harvested_power_w",
    "optimal_resistance_ohm",
    "max_power_w",
]


def circuit_coefficients(load_resistance_ohm: float, capacitance_f: float, dt: float) -> tuple[float, float]:
    """(eta_1, eta_2) = (1/(2R) + C~p/dt, 1/(2R) - C~p/dt) (1/Ohm), eq. 37."""
    g = 0.5 / load_resistance_ohm
    return g + capacitance_f / dt, g - capacitance_f / dt


def voltage_update(
    v_m: float,
    slope_rate_m: float,
    slope_rate_m1: float,
    load_resistance_ohm: float,
    capacitance_f: float,
    coupling: float,
    dt: float,
) -> float:
    """V^{m+1} = -(eta_2/eta_1) V^m + Theta/(2 eta_1) (q_c_t^{m+1} + q_c_t^m) (V), eq. 36.

    :param v_m: voltage at step m (V).
    :param slope_rate_m: rate of the slope difference across the electrodes at m (rad/s).
    :param slope_rate_m1: the same at m + 1 (rad/s).
    """
    eta1, eta2 = circuit_coefficients(load_resistance_ohm, capacitance_f, dt)
    return -eta2 / eta1 * v_m + coupling / (2.0 * eta1) * (slope_rate_m1 + slope_rate_m)


def voltage_amplitude_v(
    slope_amplitude_rad: float,
    load_resistance_ohm: float,
    capacitance_f: float,
    coupling: float,
    omega: float,
) -> float:
    """|a_2| = R Theta omega / sqrt(C~p^2 omega^2 R^2 + 1) |a_1| (V), modulus of eq. 28."""
    r = load_resistance_ohm
    return r * coupling * omega / math.sqrt((capacitance_f * omega * r) ** 2 + 1.0) * slope_amplitude_rad


def voltage_rms_v(
    slope_amplitude_rad: float,
    load_resistance_ohm: float,
    capacitance_f: float,
    coupling: float,
    omega: float,
) -> float:
    """V_rms of eq. 29 (V)."""
    return voltage_amplitude_v(
        slope_amplitude_rad, load_resistance_ohm, capacitance_f, coupling, omega
    ) / math.sqrt(2.0)


def harvested_power_w(
    slope_amplitude_rad: float,
    load_resistance_ohm: float,
    capacitance_f: float,
    coupling: float,
    omega: float,
) -> float:
    """P = V_rms^2 / R (W), section 2.1.2."""
    v = voltage_rms_v(slope_amplitude_rad, load_resistance_ohm, capacitance_f, coupling, omega)
    return v * v / load_resistance_ohm


def optimal_resistance_ohm(capacitance_f: float, omega: float) -> float:
    """R_opt = 1 / (C~p omega) (Ohm), eq. 30."""
    return 1.0 / (capacitance_f * omega)


def max_power_w(slope_amplitude_rad: float, capacitance_f: float, coupling: float, omega: float) -> float:
    """P_max = Theta^2 omega |q_c|^2 / (4 C~p) (W), eq. 30."""
    return coupling**2 * omega * slope_amplitude_rad**2 / (4.0 * capacitance_f)
