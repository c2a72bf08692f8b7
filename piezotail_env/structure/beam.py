"""Hermite finite elements of the pitching unimorph beam in the rotating frame (eqs. 38-40).

The tail is an Euler-Bernoulli beam x in [0, c] clamped at the pitching root, written in the frame
that rotates with the root pitch theta(t) (eq. 20)::

    (EI w'')'' - (T w')' + m (w_tt - theta_tt x - theta_t^2 w) + Theta V (delta'(x-x1) - delta'(x-x2)) = F_H

with the centrifugal tension T(x) = m theta_t^2 (c^2 - x^2) / 2 (eq. 6). Cubic Hermite elements
(eq. 40) give eq. 38::

    M q_tt + K(theta_t) q + Theta V B = theta_tt f_theta + F_H

and, because theta_t enters K only through theta_t^2 (eq. 39),

    K(theta_t) = K_E + theta_t^2 K_G,   K_G = K_T - M,

with K_E the bending stiffness, K_T the tension (centrifugal stiffening) matrix per unit theta_t^2
and -M the -m theta_t^2 w softening. The root node is clamped and removed, so the global degrees of
freedom are q = [w_1, w'_1, ..., w_N, w'_N] (node 1 next to the root, node N at the trailing edge).

All matrices are integrated exactly (5-point Gauss per element; the integrands are polynomials of
degree <= 8).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from piezotail_env.config import TailConfig

__all__ = [
    "BeamModel",
    "build_beam",
    "hermite_shape_functions",
    "interpolation_matrices",
    "modal_analysis",
    "ModalResult",
]

_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(5)


def hermite_shape_functions(s: np.ndarray, l: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Hermite shape functions of eq. 40 and their first two x-derivatives.

    :param s: local coordinates 0 <= s <= l within an element (m), any shape.
    :param l: element length (m).
    :return: (N, N', N''), each of shape ``s.shape + (4,)``, for the local DOFs
        (w_a, w'_a, w_b, w'_b).
    """
    xi = np.asarray(s, dtype=np.float64) / l  # eq. 40 in the local coordinate xi = s / l
    xi2, xi3 = xi * xi, xi * xi * xi
    n = np.stack(
        [1 - 3 * xi2 + 2 * xi3, l * (xi - 2 * xi2 + xi3), 3 * xi2 - 2 * xi3, l * (xi3 - xi2)], axis=-1
    )
    dn = np.stack(
        [(6 * xi2 - 6 * xi) / l, 1 - 4 * xi + 3 * xi2, (6 * xi - 6 * xi2) / l, 3 * xi2 - 2 * xi], axis=-1
    )
    ddn = np.stack([(12 * xi - 6) / l**2, (6 * xi - 4) / l, (6 - 12 * xi) / l**2, (6 * xi - 2) / l], axis=-1)
    return n, dn, ddn


@dataclass(frozen=True)
class BeamModel:
    """Assembled, clamped beam matrices of one :class:`TailConfig` (SI units).

    :ivar x_nodes: node coordinates including the clamped root, shape (N+1,) (m).
    :ivar mass: M (kg, kg m, kg m^2 blocks), shape (n, n).
    :ivar stiffness_bending: K_E from EI w'' (eq. 39, first term).
    :ivar stiffness_tension: K_T, centrifugal stiffening per unit theta_t^2 (eq. 39, second term).
    :ivar stiffness_geometric: K_G = K_T - M, so K(theta_t) = K_E + theta_t^2 K_G.
    :ivar damping: Rayleigh structural damping a M + b K_E (N s/m...).
    :ivar inertial_load: f_theta = int m x N^T dx, the load per unit theta_tt (eq. 39, F).
    :ivar coupling_vector: B = N'(x2) - N'(x1): V's moment pair on the electrodes (eq. 39,
        R_o + R_c), and the circuit reads B . q_t (eq. 25).
    :ivar coupling: Theta (N m / V), eq. 19.
    :ivar capacitance: C~p (F), eq. 24.
    :ivar rotary_inertia: I_0 = int m x^2 dx of the undeformed tail about the root (kg m^2).
    :ivar rayleigh: (a, b) damping coefficients (1/s, s).
    """

    config: TailConfig
    x_nodes: np.ndarray
    mass: np.ndarray
    stiffness_bending: np.ndarray
    stiffness_tension: np.ndarray
    stiffness_geometric: np.ndarray
    damping: np.ndarray
    inertial_load: np.ndarray
    coupling_vector: np.ndarray
    coupling: float
    capacitance: float
    rotary_inertia: float
    rayleigh: tuple[float, float]

    @property
    def n_dof(self) -> int:
        """Number of free degrees of freedom (0 for a rigid tail)."""
        return self.mass.shape[0]

    @property
    def tip_deflection_dof(self) -> int:
        """Index of w at the trailing edge."""
        return self.n_dof - 2

    @property
    def tip_slope_dof(self) -> int:
        """Index of w' at the trailing edge (the paper's q_c, eq. 26)."""
        return self.n_dof - 1

    def stiffness(self, theta_dot: float) -> np.ndarray:
        """K(theta_t) = K_E + theta_t^2 (K_T - M) (eq. 39)."""
        return self.stiffness_bending + theta_dot**2 * self.stiffness_geometric


def _element_dofs(e: int) -> np.ndarray:
    """Global (unclamped) DOF indices of element e."""
    return np.arange(2 * e, 2 * e + 4)


def _assemble(cfg: TailConfig, n_el: int) -> dict[str, np.ndarray]:
    c = cfg.chord_m
    m = cfg.mass_per_length_kg_m
    ei = cfg.bending_stiffness_n_m2
    l = c / n_el
    nfull = 2 * (n_el + 1)
    mass = np.zeros((nfull, nfull))
    k_e = np.zeros((nfull, nfull))
    k_t = np.zeros((nfull, nfull))
    f_th = np.zeros(nfull)
    s = 0.5 * l * (_GAUSS_X + 1.0)
    wq = 0.5 * l * _GAUSS_W
    n, dn, ddn = hermite_shape_functions(s, l)
    for e in range(n_el):
        xg = e * l + s
        tension = 0.5 * m * (c**2 - xg**2)  # T / theta_t^2, eq. 6
        idx = _element_dofs(e)
        sl = np.ix_(idx, idx)
        mass[sl] += m * np.einsum("q,qi,qj->ij", wq, n, n)
        k_e[sl] += ei * np.einsum("q,qi,qj->ij", wq, ddn, ddn)
        k_t[sl] += np.einsum("q,q,qi,qj->ij", wq, tension, dn, dn)
        f_th[idx] += m * np.einsum("q,q,qi->i", wq, xg, n)
    return {"mass": mass, "k_e": k_e, "k_t": k_t, "f_th": f_th}


def interpolation_matrices(
    x: np.ndarray, chord_m: float, n_elements: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Matrices mapping the clamped DOFs q to w, w' and w'' at stations x.

    ``w(x) = N @ q``, ``w'(x) = dN @ q``, ``w''(x) = ddN @ q``. This is also the consistent
    projection of point loads: a lateral force F at x has nodal load ``N.T @ F`` (eq. 39, F).

    :param x: stations 0 <= x <= c (m), 1-D.
    :param chord_m: beam length c (m).
    :param n_elements: number of elements.
    :return: (N, dN, ddN), each of shape (len(x), 2 n_elements).
    """
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    if np.any(x < -1e-12 * chord_m) or np.any(x > chord_m * (1 + 1e-12)):
        raise ValueError(f"stations x must lie in [0, {chord_m:g}] m")
    l = chord_m / n_elements
    e = np.clip(np.floor(x / l).astype(np.int64), 0, n_elements - 1)
    s = np.clip(x - e * l, 0.0, l)
    s[np.abs(s - l) <= 1e-12 * l] = l  # a station on a node: exact nodal values
    s[s <= 1e-12 * l] = 0.0
    n, dn, ddn = hermite_shape_functions(s, l)
    nfull = 2 * (n_elements + 1)
    out = []
    for loc in (n, dn, ddn):
        full = np.zeros((x.size, nfull))
        for k in range(4):
            np.add.at(full, (np.arange(x.size), 2 * e + k), loc[:, k])
        out.append(full[:, 2:])  # clamp: drop w_0, w'_0
    return out[0], out[1], out[2]


def _rayleigh(mass: np.ndarray, k_e: np.ndarray, zeta: float) -> tuple[float, float]:
    if zeta == 0.0 or mass.shape[0] < 2:
        return 0.0, 0.0
    w = np.sqrt(_generalized_eigvalsh(k_e, mass)[:2])
    a = 2.0 * zeta * w[0] * w[1] / (w[0] + w[1])
    b = 2.0 * zeta / (w[0] + w[1])
    return float(a), float(b)


def _generalized_eigh(k: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve K phi = lam M phi (M SPD) by Cholesky reduction; M-orthonormal modes."""
    lc = np.linalg.cholesky(m)
    linv = np.linalg.inv(lc)
    a = linv @ k @ linv.T
    lam, y = np.linalg.eigh(0.5 * (a + a.T))
    return lam, linv.T @ y


def _generalized_eigvalsh(k: np.ndarray, m: np.ndarray) -> np.ndarray:
    return _generalized_eigh(k, m)[0]


@functools.lru_cache(maxsize=64)
def build_beam(cfg: TailConfig) -> BeamModel:
    """Assemble and clamp the beam of ``cfg`` (eqs. 39-40). Cached per configuration."""
    c = cfg.chord_m
    m = cfg.mass_per_length_kg_m
    n_el = cfg.n_elements
    x_nodes = np.linspace(0.0, c, n_el + 1)
    rotary = m * c**3 / 3.0
    if cfg.rigid:
        z = np.zeros((0, 0))
        return BeamModel(cfg, x_nodes, z, z, z, z, z, np.zeros(0), np.zeros(0), 0.0, 0.0, rotary, (0.0, 0.0))
    a = _assemble(cfg, n_el)
    free = slice(2, None)
    mass = a["mass"][free, free].copy()
    k_e = a["k_e"][free, free].copy()
    k_t = a["k_t"][free, free].copy()
    f_th = a["f_th"][free].copy()
    _, dn, _ = interpolation_matrices(np.array([cfg.electrode_x1_m, cfg.electrode_x2_m]), c, n_el)
    bvec = dn[1] - dn[0] if cfg.piezo else np.zeros(mass.shape[0])
    ra, rb = _rayleigh(mass, k_e, cfg.damping_ratio)
    for arr in (mass, k_e, k_t, f_th, bvec):
        arr.setflags(write=False)
    k_g = k_t - mass
    k_g.setflags(write=False)
    damping = ra * mass + rb * k_e
    damping.setflags(write=False)
    return BeamModel(
        config=cfg,
        x_nodes=x_nodes,
        mass=mass,
        stiffness_bending=k_e,
        stiffness_tension=k_t,
        stiffness_geometric=k_g,
        damping=damping,
        inertial_load=f_th,
        coupling_vector=bvec,
        coupling=cfg.coupling_n_m_per_v,
        capacitance=cfg.capacitance_f,
        rotary_inertia=rotary,
        rayleigh=(ra, rb),
    )


@dataclass(frozen=True)
class ModalResult:
    """In-vacuo modes of the clamped beam (theta_t = 0).

    :ivar frequencies_hz: natural frequencies (Hz), ascending.
    :ivar modes: M-orthonormal mode shapes, columns, shape (n_dof, n_modes).
    :ivar circuit: "short" (R -> 0, V = 0) or "open" (R -> inf).
    """

    frequencies_hz: np.ndarray
    modes: np.ndarray
    circuit: str


def modal_analysis(cfg: TailConfig, circuit: str = "short", n_modes: int | None = None) -> ModalResult:
    """Natural frequencies and modes of the non-rotating beam in vacuo.

    Short circuit (R -> 0): V = 0 and the modes are those of K_E. Open circuit (R -> inf): eq. 25
    integrates to V = Theta B.q / C~p, and the term Theta V B of eq. 38 becomes the stiffness
    (Theta^2 / C~p) B B^T, i.e. a rotational spring across the electrodes (at the trailing edge
    for full coverage).

    :param circuit: "short" or "open".
    :param n_modes: number of modes returned (default all).
    """
    if circuit not in ("short", "open"):
        raise ValueError(f"circuit must be 'short' or 'open', got {circuit!r}")
    beam = build_beam(cfg)
    if beam.n_dof == 0:
        raise ValueError("modal_analysis needs a flexible tail (rigid=False)")
    k = np.array(beam.stiffness_bending)
    if circuit == "open" and beam.capacitance > 0.0:
        k = k + beam.coupling**2 / beam.capacitance * np.outer(beam.coupling_vector, beam.coupling_vector)
    lam, phi = _generalized_eigh(k, beam.mass)
    n = beam.n_dof if n_modes is None else min(int(n_modes), beam.n_dof)
    return ModalResult(np.sqrt(np.maximum(lam[:n], 0.0)) / (2.0 * math.pi), phi[:, :n], circuit)
