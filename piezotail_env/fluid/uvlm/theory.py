"""Reference results of thin-airfoil and wing theory used to validate the UVLM.

* :func:`theodorsen` - Theodorsen's function C(k) = H1(k) / (H1(k) + i H0(k)) (Hankel functions of
  the second kind; needs scipy, a dev dependency).
* :func:`garrick_pitching` - mean thrust, input power and efficiency of a 2D flat plate pitching
  harmonically about x = a b (a in half chords from mid-chord; a = -1 is the leading edge):
  Theodorsen's lift and moment (Theodorsen 1935, NACA Rep. 496) and Garrick's leading-edge suction
  (Garrick 1936, NACA Rep. 567).
* :func:`wagner_jones` - R. T. Jones' two-exponential approximation of Wagner's function.
* :func:`helmbold_lift_slope`, :func:`lifting_line_lift_slope` - lift slopes of rectangular flat
  plates (Helmbold's lifting-surface approximation; Prandtl's lifting line solved by Glauert's
  series).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "theodorsen",
    "garrick_pitching",
    "wagner_jones",
    "helmbold_lift_slope",
    "lifting_line_lift_slope",
]


def theodorsen(k: float) -> complex:
    """C(k) = F + i G for reduced frequency k = omega b / U (b = half chord), k > 0."""
    from scipy.special import hankel2  # dev dependency, imported lazily

    h0, h1 = hankel2(0, k), hankel2(1, k)
    return complex(h1 / (h1 + 1j * h0))


def garrick_pitching(k: float, a: float = -1.0) -> dict:
    """Linear 2D theory of a flat plate pitching alpha = alpha0 sin(omega t) about x = a b.

    Per unit span, with b the half chord: Q = U alpha + b (1/2 - a) alpha_dot (downwash at 3/4 c),
    L = pi rho b^2 (U alpha_dot - b a alpha_ddot) + 2 pi rho U b C Q (up),
    M = pi rho b^2 (-U b (1/2 - a) alpha_dot - b^2 (1/8 + a^2) alpha_ddot)
        + 2 pi rho U b^2 (a + 1/2) C Q (nose up, about the pivot),
    leading-edge suction S_F = pi rho b S^2 with S = (2 C Q - b alpha_dot) / sqrt 2,
    thrust T = S_F - alpha L, input power P = -M alpha_dot.

    :return: dict with ``C_T``, ``C_P`` (time means, per alpha0^2, on 1/2 rho U^2 c and
        1/2 rho U^3 c), ``eta`` = mean T U / mean P, and ``C_L_amp`` (|lift| amplitude / alpha0).
    """
    b = 1.0
    u = 1.0
    rho = 1.0
    w = k * u / b
    c_k = theodorsen(k)
    al = 1.0 + 0j
    ald = 1j * w * al
    aldd = -(w**2) * al
    q = u * al + b * (0.5 - a) * ald
    lift = math.pi * rho * b**2 * (u * ald - b * a * aldd) + 2 * math.pi * rho * u * b * c_k * q
    mom = (
        math.pi * rho * b**2 * (-u * b * (0.5 - a) * ald - b**2 * (0.125 + a**2) * aldd)
        + 2 * math.pi * rho * u * b**2 * (a + 0.5) * c_k * q
    )
    s = (2 * c_k * q - b * ald) / math.sqrt(2.0)
    thrust = math.pi * rho * b * 0.5 * abs(s) ** 2 - 0.5 * (al * np.conj(lift)).real
    power = -0.5 * (mom * np.conj(ald)).real
    qc = 0.5 * rho * u**2 * 2 * b
    return {
        "C_T": float(thrust / qc),
        "C_P": float(power / (qc * u)),
        "eta": float(thrust * u / power),
        "C_L_amp": float(abs(lift) / qc),
    }


def wagner_jones(s: np.ndarray) -> np.ndarray:
    """Wagner's function Phi(s) ~ 1 - 0.165 e^{-0.0455 s} - 0.335 e^{-0.3 s} (R. T. Jones 1938),
    s = U t / b the distance travelled in half chords; Phi(0) = 0.5."""
    s = np.asarray(s, dtype=np.float64)
    return 1.0 - 0.165 * np.exp(-0.0455 * s) - 0.335 * np.exp(-0.3 * s)


def helmbold_lift_slope(aspect_ratio: float) -> float:
    """Helmbold's (Kuchemann's) lifting-surface approximation for unswept wings (1/rad):
    2 pi A / (2 + sqrt(A^2 + 4))."""
    return 2 * math.pi * aspect_ratio / (2 + math.sqrt(aspect_ratio**2 + 4))


def lifting_line_lift_slope(aspect_ratio: float, n_terms: int = 200) -> float:
    """Prandtl's lifting line for a rectangular wing with a 2D slope of 2 pi (1/rad), solved by
    Glauert's sine series (symmetric terms, collocation at n_terms stations)."""
    th = (np.arange(1, n_terms + 1) - 0.5) * math.pi / (2 * n_terms)
    n = 2 * np.arange(n_terms) + 1
    mu = 2 * math.pi / (4 * aspect_ratio)
    mat = np.sin(np.outer(th, n)) * (mu * n / np.sin(th)[:, None] + 1.0)
    coef = np.linalg.solve(mat, mu * np.ones(n_terms))
    return float(math.pi * aspect_ratio * coef[0])
