"""Independent closed-form references for the piezoelectric unimorph tail.

Pure numpy/scipy; deliberately imports nothing from ``piezotail_env`` so that the
finite-element model can be tested against it.

Model (paper /work/shared/seeds/000_897bb3666349ec6f.txt, section 2.1): an
Euler-Bernoulli beam in the frame rotating with the pitching root, small rotation,
centrifugal tension and fluid loads neglected (eq. 20 with T = 0, F_H = 0,
theta_dot^2 w dropped), electrodes on [x1, x2] (the remark after eq. 17), Rayleigh damping::

    EI w'''' + m w_tt + a m w_t + b EI w_t'''' + Theta V [d'(x-x1) - d'(x-x2)] = m x theta_tt
    C_p dV/dt + V/R = Theta d/dt [w'(x2) - w'(x1)]                    (eqs. 23-26)

clamped at x = 0 (w = w' = 0), free at x = L.  The internal moment (eq. 17, with
Kelvin-Voigt damping) is M = EI (w'' + b w_t'') + Theta V chi(x), where
chi = H(x-x1) - H(x-x2).  Because M'' is the distributed term, M and M' = shear are
continuous across x1, x2 and M(L) = M'(L) = 0.  This follows equally from the weak form,
where the electrical virtual work is Theta V (dw'(x2) - dw'(x1)).  In the frequency
domain, with D = EI (1 + i omega b):

* w, w', w''' are continuous everywhere;
* D [w''(x1+) - w''(x1-)] = -Theta V ,  D [w''(x2+) - w''(x2-)] = +Theta V ;
* free end: D w''(L) = -Theta V chi(L-), w'''(L) = 0 (so D w''(L) = -Theta V if x2 = L).

Phasor convention: theta(t) = Re(theta0 e^{i omega t}), q(t) = Re(Q e^{i omega t}) for every
response quantity Q.  The amplitude is |Q| (the paper's a1, a2 of eq. 27).  Mean power
= |V|^2 / (2 R)  (= V_rms^2 / R, eq. 29).

SI units throughout: EI [N m^2], m [kg/m], L, x, x1, x2 [m], Theta [N m/V], Cp [F],
R [ohm] (0 and numpy.inf allowed), omega [rad/s], theta0 [rad], a [1/s], b [s],
k_rot [N m/rad].
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

__all__ = [
    "cantilever_roots",
    "clamped_guided_roots",
    "cantilever_modes",
    "modal_load_factors",
    "spring_tip_frequencies_hz",
    "HarmonicResponse",
    "harmonic_response_exact",
    "harmonic_response_modal",
    "mean_root_power_w",
    "static_tip_slope_per_theta_tt",
]


# ---------------------------------------------------------------------------
# 1. Characteristic roots
# ---------------------------------------------------------------------------
def cantilever_roots(n: int) -> np.ndarray:
    """First ``n`` roots z = beta L of the clamped-free equation 1 + cos z cosh z = 0.

    Solved as cos z + sech z = 0 (same roots, no overflow); root k lies within 0.4 of
    (k - 1/2) pi, where the function changes sign.  brentq to ~1e-15 absolute.
    Known values: 1.8751040687, 4.6940911330, 7.8547574382, 10.9955407349, ...
    """

    def f(z):
        return math.cos(z) + 1.0 / math.cosh(z) if z < 700 else math.cos(z)

    out = np.empty(n)
    for k in range(1, n + 1):
        c = (k - 0.5) * math.pi
        out[k - 1] = brentq(f, c - 0.4, c + 0.4, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
    return out


def clamped_guided_roots(n: int) -> np.ndarray:
    """First ``n`` roots of tan z + tanh z = 0 (clamped at 0, w' = w''' = 0 at L).

    Equivalent to sin z cosh z + cos z sinh z = 0, i.e. sin z + cos z tanh z = 0;
    root k lies in ((k - 1/2) pi, k pi) (2.3650, 5.4978, 8.6394, ...; -> (k - 1/4) pi).
    """

    def f(z):
        return math.sin(z) + math.cos(z) * math.tanh(z)

    out = np.empty(n)
    for k in range(1, n + 1):
        out[k - 1] = brentq(
            f,
            (k - 0.5) * math.pi + 1e-9,
            k * math.pi - 1e-9,
            xtol=1e-15,
            rtol=4 * np.finfo(float).eps,
            maxiter=200,
        )
    return out


# ---------------------------------------------------------------------------
# 2. Clamped-free modes, overflow/cancellation free
# ---------------------------------------------------------------------------
def _mode_parts(z: float, s: np.ndarray):
    """Return (sigma, E0, E1) for root z and s = beta x in [0, z].

    phi ~ cosh s - cos s - sigma (sinh s - sin s), with
    sigma = (sinh z - sin z)/(cosh z + cos z).  The growing pair is rewritten with
    decaying exponentials only (numerator and denominator multiplied by 2 e^{-z}):

      E0(s) = cosh s - sigma sinh s
            = [e^{-s} + e^{s-2z} + cos z (e^{s-z} + e^{-s-z}) + sin z (e^{s-z} - e^{-s-z})]
              / (1 + e^{-2z} + 2 cos z e^{-z})
      E1(s) = dE0/ds = sinh s - sigma cosh s
            = [-e^{-s} + e^{s-2z} + cos z (e^{s-z} - e^{-s-z}) + sin z (e^{s-z} + e^{-s-z})]
              / (same)
    Every exponential has a non-positive argument for 0 <= s <= z.
    """
    ez = math.exp(-z)
    den = 1.0 + ez * ez + 2.0 * math.cos(z) * ez
    sigma = (1.0 - ez * ez - 2.0 * math.sin(z) * ez) / den
    em = np.exp(-s)
    e2 = np.exp(s - 2.0 * z)
    ep = np.exp(s - z)
    emz = np.exp(-s - z)
    cz, sz = math.cos(z), math.sin(z)
    E0 = (em + e2 + cz * (ep + emz) + sz * (ep - emz)) / den
    E1 = (-em + e2 + cz * (ep - emz) + sz * (ep + emz)) / den
    return sigma, E0, E1


def cantilever_modes(x, L: float, m: float, n: int):
    """Mass-normalised clamped-free modes of a uniform Euler-Bernoulli beam.

    phi_r(x) = [cosh b x - cos b x - sigma_r (sinh b x - sin b x)] / sqrt(m L),
    sigma_r = (sinh b L - sin b L)/(cosh b L + cos b L), b = beta_r = z_r / L
    (z_r from :func:`cantilever_roots`), so that int_0^L m phi_r phi_s dx = delta_rs and
    int_0^L EI phi_r'' phi_s'' dx = omega_r^2 delta_rs, omega_r = beta_r^2 sqrt(EI/m).
    Evaluated through :func:`_mode_parts` (decaying exponentials only): stable for any
    beta L (tested to beta L ~ 95).  Sign convention: phi_r''(0) = +2 beta_r^2/sqrt(mL) > 0.

    Parameters: x [m] (array, 0 <= x <= L), L [m], m [kg/m], n number of modes.
    Returns ``(beta, phi, dphi, ddphi)``: beta shape (n,) [1/m]; phi, dphi (= d/dx),
    ddphi (= d2/dx2) of shape (n, len(x)).
    """
    x = np.atleast_1d(np.asarray(x, dtype=float))
    z = cantilever_roots(n)
    beta = z / L
    nrm = 1.0 / math.sqrt(m * L)
    phi = np.empty((n, x.size))
    dphi = np.empty_like(phi)
    ddphi = np.empty_like(phi)
    for r in range(n):
        s = beta[r] * x
        sig, E0, E1 = _mode_parts(z[r], s)
        cs, sn = np.cos(s), np.sin(s)
        phi[r] = nrm * (E0 - cs + sig * sn)
        dphi[r] = nrm * beta[r] * (E1 + sn + sig * cs)
        ddphi[r] = nrm * beta[r] ** 2 * (E0 + cs - sig * sn)
    return beta, phi, dphi, ddphi


def _mode_dddphi(x, L, m, n):
    """Third derivative of the modes of :func:`cantilever_modes` (for BC self-checks)."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    z = cantilever_roots(n)
    beta = z / L
    nrm = 1.0 / math.sqrt(m * L)
    out = np.empty((n, x.size))
    for r in range(n):
        s = beta[r] * x
        sig, E0, E1 = _mode_parts(z[r], s)
        out[r] = nrm * beta[r] ** 3 * (E1 - np.sin(s) - sig * np.cos(s))
    return out


def modal_load_factors(L: float, m: float, n: int) -> np.ndarray:
    """f_r = int_0^L m x phi_r dx (pitch-inertia participation, kg^{1/2} m).

    Closed form: from phi'''' = beta^4 phi and the free-end conditions,
    int x phi dx = phi''(0)/beta^4 = 2 / (beta^2 sqrt(m L)), so f_r = 2 sqrt(m/L)/beta_r^2.
    """
    beta = cantilever_roots(n) / L
    return 2.0 * math.sqrt(m / L) / beta**2


# ---------------------------------------------------------------------------
# 3. Rotational spring at the free end
# ---------------------------------------------------------------------------
def _spring_det(z: float, kappa: float) -> float:
    """4x4 characteristic determinant, dimensionless (xi = x/L, kappa = k_rot L / EI).

    w = A cos(z xi) + B sin(z xi) + C e^{-z xi} + D e^{z (xi - 1)}  (same span as
    cos, sin, cosh, sinh for z > 0, all entries bounded).  Rows:
      w(0) = 0,  w'(0)/z = 0,
      cos(a) w''(1)/z^2 + sin(a) w'(1)/z = 0  with tan(a) = kappa / z (EI w'' = -k w'),
      w'''(1)/z^3 = 0.
    kappa = inf gives w'(1) = 0 (clamped-guided).
    """
    e = math.exp(-z)
    c, s = math.cos(z), math.sin(z)
    if np.isinf(kappa):
        ca, sa = 0.0, 1.0
    else:
        hyp = math.hypot(z, kappa)
        ca, sa = z / hyp, kappa / hyp
    # derivative-k rows (divided by z^k) of the basis at xi = 1
    d1 = np.array([-s, c, -e, 1.0])
    d2 = np.array([-c, -s, e, 1.0])
    d3 = np.array([s, -c, -e, 1.0])
    M = np.array(
        [
            [1.0, 0.0, 1.0, e],
            [0.0, 1.0, -1.0, e],
            ca * d2 + sa * d1,
            d3,
        ]
    )
    return float(np.linalg.det(M))


def spring_tip_frequencies_hz(EI: float, m: float, L: float, k_rot: float, n: int) -> np.ndarray:
    """Natural frequencies [Hz] of a clamped beam whose free end carries a rotational
    spring k_rot [N m/rad] to ground: EI w''(L) = -k_rot w'(L), w'''(L) = 0.

    The 4x4 determinant of :func:`_spring_det` is scanned on a fine grid in z = beta L,
    each sign change refined with brentq; f = z^2 sqrt(EI/m) / (2 pi L^2).
    k_rot = 0 reproduces :func:`cantilever_roots`; k_rot = inf the clamped-guided roots.
    Physical use: the open-circuit piezo beam (R = inf, full electrodes, no damping) is
    exactly this beam with k_rot = Theta^2 / Cp (V = Theta w'(L)/Cp, EI w''(L) = -Theta V).
    """
    kappa = math.inf if np.isinf(k_rot) else k_rot * L / EI
    roots = []
    z_lo, dz = 0.5, 0.01
    f_lo = _spring_det(z_lo, kappa)
    while len(roots) < n:
        z_hi = z_lo + dz
        f_hi = _spring_det(z_hi, kappa)
        if f_lo == 0.0:
            roots.append(z_lo)
        elif f_lo * f_hi < 0:
            roots.append(
                brentq(
                    _spring_det,
                    z_lo,
                    z_hi,
                    args=(kappa,),
                    xtol=1e-15,
                    rtol=4 * np.finfo(float).eps,
                    maxiter=200,
                )
            )
        z_lo, f_lo = z_hi, f_hi
    z = np.array(roots[:n])
    return z**2 / L**2 * math.sqrt(EI / m) / (2.0 * math.pi)


# ---------------------------------------------------------------------------
# Result container
# ---------------------------------------------------------------------------
@dataclass
class HarmonicResponse:
    """Steady harmonic response to theta = Re(theta0 e^{i omega t}).

    Complex phasors (time signal = Re(phasor e^{i omega t})):
      tip_slope        w'(L)                 [rad]
      tip_deflection   w(L)                  [m]   (rotating-frame deflection)
      voltage          V                     [V]
      delta_slope      w'(x2) - w'(x1)       [rad] (drives the circuit, eq. 25)
    Amplitudes: tip_slope_amp, tip_deflection_amp, voltage_amp (= abs of the phasors).
    power_mean_w = |V|^2 / (2 R) [W] (0 for R = 0 or inf).
    shape(x, k=0): k-th x-derivative of the complex deflection phasor at x (array)
                   (k = 0..3 for the exact solution, 0..2 for the modal one).
    """

    omega: float
    theta0: float
    R: float
    tip_slope: complex
    tip_deflection: complex
    voltage: complex
    delta_slope: complex
    tip_slope_amp: float
    tip_deflection_amp: float
    voltage_amp: float
    power_mean_w: float
    shape: Callable = field(repr=False, compare=False, default=None)


def _power(V: complex, R: float) -> float:
    if R == 0 or np.isinf(R):
        return 0.0
    return abs(V) ** 2 / (2.0 * R)


def _make_response(omega, theta0, R, tip_slope, tip_defl, V, dslope, shape):
    return HarmonicResponse(
        omega=float(omega),
        theta0=float(theta0),
        R=float(R),
        tip_slope=complex(tip_slope),
        tip_deflection=complex(tip_defl),
        voltage=complex(V),
        delta_slope=complex(dslope),
        tip_slope_amp=abs(tip_slope),
        tip_deflection_amp=abs(tip_defl),
        voltage_amp=abs(V),
        power_mean_w=_power(V, R),
        shape=shape,
    )


def _check_electrodes(L, x1, x2):
    x2 = L if x2 is None else float(x2)
    x1 = float(x1)
    if not (0.0 <= x1 < x2 <= L):
        raise ValueError(f"need 0 <= x1 < x2 <= L, got x1={x1}, x2={x2}, L={L}")
    return x1, x2


# ---------------------------------------------------------------------------
# 4. Exact (continuum) harmonic solution
# ---------------------------------------------------------------------------
_KRYLOV_MAX = 2.5  # |beta| * segment length below which the Krylov series basis is used
_NSERIES = 16
_FACT = np.array([math.factorial(i) for i in range(4 * _NSERIES + 4)], dtype=float)


class _SegmentBasis:
    """Homogeneous solutions of w'''' = q w (q = beta^4 complex) on one segment of length
    ell, in the local coordinate xi in [0, ell], with bounded, well-conditioned bases:

    * |beta| ell <= 2.5: Krylov functions u_j(xi) = xi^{j-1} sum_k (q xi^4)^k / (4k+j-1)!
      (-> 1, xi, xi^2/2, xi^3/6 as q -> 0; u1' = q u4, u2' = u1, u3' = u2, u4' = u3);
    * otherwise: exp(lam (xi - ref)) for lam in {beta, -beta, i beta, -i beta}, with
      ref = ell where Re(lam) > 0 and ref = 0 otherwise, so every |basis| <= 1.
    """

    def __init__(self, q: complex, ell: float):
        self.q = complex(q)
        self.ell = float(ell)
        beta = self.q**0.25
        self.krylov = abs(beta) * ell <= _KRYLOV_MAX
        if not self.krylov:
            self.lam = np.array([beta, -beta, 1j * beta, -1j * beta])
            self.ref = np.where(self.lam.real > 0, ell, 0.0)

    def __call__(self, xi, k: int) -> np.ndarray:
        """k-th derivative of the 4 basis functions at xi (array) -> shape (len(xi), 4)."""
        xi = np.atleast_1d(np.asarray(xi, dtype=float))
        if self.krylov:
            t = self.q * xi**4
            u = np.zeros((xi.size, 4), dtype=complex)
            for j in range(4):
                tk = np.ones_like(t)
                acc = np.zeros_like(t)
                for kk in range(_NSERIES):
                    acc = acc + tk / _FACT[4 * kk + j]
                    tk = tk * t
                u[:, j] = xi**j * acc
            for _ in range(k):
                u = np.column_stack([self.q * u[:, 3], u[:, 0], u[:, 1], u[:, 2]])
            return u
        lam = self.lam[None, :]
        return lam**k * np.exp(lam * (xi[:, None] - self.ref[None, :]))


def _equilibrate_solve(A: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve A y = rhs after a few passes of row/column max-norm equilibration."""
    A = A.copy()
    rhs = rhs.copy()
    col = np.ones(A.shape[1])
    for _ in range(3):
        r = np.max(np.abs(A), axis=1)
        r[r == 0] = 1.0
        A /= r[:, None]
        rhs /= r
        c = np.max(np.abs(A), axis=0)
        c[c == 0] = 1.0
        A /= c[None, :]
        col /= c
    y = np.linalg.solve(A, rhs)
    return y * col


def _exact_solution(EI, m, L, Theta, Cp, R, omega, theta0, x1, x2, a, b):  # noqa: C901 - one linear system, assembled block by block as derived
    """Assemble and solve the exact segment system; returns (V, shape, nodes, x1, x2, segs)."""
    x1, x2 = _check_electrodes(L, x1, x2)
    if omega <= 0:
        raise ValueError("omega must be > 0")
    D = EI * (1.0 + 1j * omega * b)
    q = m * (omega**2 - 1j * omega * a) / D  # beta^4
    c_p = theta0 * omega / (omega - 1j * a)  # particular w_p = c_p x
    nodes = [0.0]
    if x1 > 0.0:
        nodes.append(x1)
    if x2 < L:
        nodes.append(x2)
    nodes.append(float(L))
    nodes = np.array(nodes)
    nseg = nodes.size - 1
    segs = [_SegmentBasis(q, nodes[s + 1] - nodes[s]) for s in range(nseg)]
    mids = 0.5 * (nodes[:-1] + nodes[1:])
    chi = ((mids > x1) & (mids < x2)).astype(float)  # electrode indicator
    N = 4 * nseg + 1
    iV = 4 * nseg
    A = np.zeros((N, N), dtype=complex)
    rhs = np.zeros(N, dtype=complex)
    row = 0
    # clamp: w(0) = 0, w'(0) = 0  (w_p(0) = 0, w_p'(0) = c_p)
    A[row, 0:4] = segs[0](0.0, 0)[0]
    row += 1
    A[row, 0:4] = segs[0](0.0, 1)[0]
    rhs[row] = -c_p
    row += 1
    # interior nodes: continuity of w, w', w''' and the moment jump in w''
    for s in range(1, nseg):
        ellL = segs[s - 1].ell
        for k in range(4):
            left = segs[s - 1](ellL, k)[0]
            right = segs[s](0.0, k)[0]
            if k == 2:
                A[row, 4 * s : 4 * s + 4] = D * right
                A[row, 4 * (s - 1) : 4 * s] = -D * left
                A[row, iV] = Theta * (chi[s] - chi[s - 1])
            else:
                A[row, 4 * s : 4 * s + 4] = right
                A[row, 4 * (s - 1) : 4 * s] = -left
            row += 1
    # free end: D w''(L) + Theta V chi(L-) = 0, w'''(L) = 0
    sl = nseg - 1
    A[row, 4 * sl : 4 * sl + 4] = D * segs[sl](segs[sl].ell, 2)[0]
    A[row, iV] = Theta * chi[sl]
    row += 1
    A[row, 4 * sl : 4 * sl + 4] = segs[sl](segs[sl].ell, 3)[0]
    row += 1

    # circuit: V (1/R + i w Cp) = i w Theta (w'(x2) - w'(x1)); particular part cancels
    def slope_row(xp):
        v = np.zeros(N, dtype=complex)
        s = int(np.clip(np.searchsorted(nodes, xp, side="right") - 1, 0, nseg - 1))
        v[4 * s : 4 * s + 4] = segs[s](xp - nodes[s], 1)[0]
        return v

    if R == 0:
        A[row, iV] = 1.0
    else:
        G = 0.0 if np.isinf(R) else 1.0 / R
        A[row] = -1j * omega * Theta * (slope_row(x2) - slope_row(x1))
        A[row, iV] += G + 1j * omega * Cp
    row += 1
    assert row == N
    y = _equilibrate_solve(A, rhs)
    coef = y[:iV].reshape(nseg, 4)
    V = y[iV]

    def shape(x, k=0):
        x = np.atleast_1d(np.asarray(x, dtype=float))
        out = np.zeros(x.size, dtype=complex)
        idx = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, nseg - 1)
        for s in range(nseg):
            msk = idx == s
            if np.any(msk):
                out[msk] = segs[s](x[msk] - nodes[s], k) @ coef[s]
        if k == 0:
            out += c_p * x
        elif k == 1:
            out += c_p
        return out

    return V, shape, nodes, x1, x2, segs


def harmonic_response_exact(
    EI, m, L, Theta, Cp, R, omega, theta0, x1=0.0, x2=None, a=0.0, b=0.0
) -> HarmonicResponse:
    """Exact steady harmonic solution (no modal truncation) of the coupled beam-circuit
    system of the module docstring (paper eqs. 17, 20, 23-26 with T = F_H = 0).

    Drive theta = theta0 e^{i omega t}, so the load is m x theta_tt = -m omega^2 theta0 x.
    In the frequency domain  D w'''' - m (omega^2 - i omega a) w = -m omega^2 theta0 x,
    D = EI (1 + i omega b).  On every segment between the points {0, x1, x2, L}:
        w = c_p x + (homogeneous),  c_p = theta0 omega^2/(omega^2 - i omega a),
    the homogeneous part solving w'''' = beta^4 w, beta^4 = m (omega^2 - i omega a)/D,
    written in a bounded basis (:class:`_SegmentBasis`).  Conditions: clamp w = w' = 0;
    continuity of w, w', w''' and D [w''] = -Theta V [chi] at x1, x2 (a jump at x1 = 0 is
    absorbed by the clamp reaction; at x2 = L it enters the free-end condition
    D w''(L) = -Theta V); w'''(L) = 0; circuit V (1/R + i omega Cp) = i omega Theta
    (w'(x2) - w'(x1)) (eq. 25/28).  One complex (4 n_seg + 1) linear system.

    Arguments (SI): EI [N m^2], m [kg/m], L [m], Theta [N m/V], Cp [F], R [ohm]
    (0 = short circuit, numpy.inf = open circuit), omega [rad/s] > 0, theta0 [rad],
    x1, x2 [m] electrode ends (x2=None -> L), a [1/s], b [s] Rayleigh coefficients
    (2 zeta_r omega_r = a + b omega_r^2).  Returns :class:`HarmonicResponse`.
    """
    V, shape, nodes, x1, x2, _ = _exact_solution(EI, m, L, Theta, Cp, R, omega, theta0, x1, x2, a, b)
    tip = shape(np.array([L]), 1)[0]
    tipw = shape(np.array([L]), 0)[0]
    ds = shape(np.array([x2]), 1)[0] - shape(np.array([x1]), 1)[0]
    return _make_response(omega, theta0, R, tip, tipw, V, ds, shape)


# ---------------------------------------------------------------------------
# Static flexibilities (used by the residual correction and by the self-checks)
# ---------------------------------------------------------------------------
def static_tip_slope_per_theta_tt(EI, m, L, x=None):
    """Static slope w'(x) of a cantilever under p(x) = m x (per unit theta_tt) [rad s^2].

    M(x) = m [(L^3 - x^3)/3 - x (L^2 - x^2)/2], so
    w'(x) = (m/EI) [L^3 x/3 - L^2 x^2/4 + x^4/24];  w'(L) = m L^4 / (8 EI)
    (= p0 L^3/(8 EI) for p0 = m L).
    """
    x = L if x is None else np.asarray(x, dtype=float)
    return m / EI * (L**3 * x / 3.0 - L**2 * x**2 / 4.0 + x**4 / 24.0)


def _static_slope_per_volt(EI, L, Theta, x1, x2, x):
    """Static w'(x) per volt: M = 0 => EI w'' = -Theta chi => w' = -Theta (clip(x)-x1)/EI."""
    return -Theta * (np.clip(x, x1, x2) - x1) / EI


# ---------------------------------------------------------------------------
# 5. Modal (Erturk-Inman) harmonic solution
# ---------------------------------------------------------------------------
def harmonic_response_modal(
    EI,
    m,
    L,
    Theta,
    Cp,
    R,
    omega,
    theta0,
    x1=0.0,
    x2=None,
    a=0.0,
    b=0.0,
    n_modes=40,
    residual_correction=False,
) -> HarmonicResponse:
    """Same problem as :func:`harmonic_response_exact` by modal expansion with the
    clamped-free modes of :func:`cantilever_modes` (Erturk & Inman distributed-parameter
    model, the paper's ref. [40]):

        eta_r'' + 2 zeta_r omega_r eta_r' + omega_r^2 eta_r + chi_r V = f_r theta_tt,
        Cp V' + V/R = sum_r chi_r eta_r',
        chi_r = Theta (phi_r'(x2) - phi_r'(x1)),  f_r = int m x phi_r dx,
        2 zeta_r omega_r = a + b omega_r^2,  w = sum_r phi_r eta_r.

    In the frequency domain, Delta_r = omega_r^2 (1 + i omega b) - omega^2 + i omega a,
    eta_r = (-omega^2 theta0 f_r - chi_r V)/Delta_r, and V follows from the circuit
    V (1/R + i omega Cp) = i omega Theta (w'(x2) - w'(x1)) = i omega sum_r chi_r eta_r.

    The slope series driven by the point couples converges only like 1/N (w' has a kink
    at x1, x2).  ``residual_correction=True`` adds the quasi-static contribution of the
    truncated modes (mode-acceleration): the exact static flexibilities
    (:func:`static_tip_slope_per_theta_tt`, :func:`_static_slope_per_volt`) minus their
    N-term modal sums, divided by (1 + i omega b).  Default False = plain expansion.
    Same arguments and return type as the exact solver plus n_modes.
    """
    x1, x2 = _check_electrodes(L, x1, x2)
    pts = np.array([x1, x2, L])
    beta, phi, dphi, _ = cantilever_modes(pts, L, m, n_modes)
    wr2 = beta**4 * EI / m
    fr = modal_load_factors(L, m, n_modes)
    chi = Theta * (dphi[:, 1] - dphi[:, 0])
    Dl = wr2 * (1.0 + 1j * omega * b) - omega**2 + 1j * omega * a
    tht = -(omega**2) * theta0  # theta_tt phasor
    # response quantity Q(x) = P_Q theta_tt + S_Q V for Q in {w'(x1), w'(x2), w'(L), w(L)}
    rows = np.vstack([dphi[:, 0], dphi[:, 1], dphi[:, 2], phi[:, 2]])
    P = rows @ (fr / Dl)
    S = -(rows @ (chi / Dl))
    if residual_correction:
        kb = 1.0 + 1j * omega * b
        xs = pts
        P[:3] += (static_tip_slope_per_theta_tt(EI, m, L, xs) - dphi.T @ (fr / wr2)) / kb
        S[:3] += (_static_slope_per_volt(EI, L, Theta, x1, x2, xs) + dphi.T @ (chi / wr2)) / kb
    dP = P[1] - P[0]
    dS = S[1] - S[0]
    if R == 0:
        V = 0.0 + 0.0j
    else:
        G = 0.0 if np.isinf(R) else 1.0 / R
        V = 1j * omega * Theta * dP * tht / (G + 1j * omega * Cp - 1j * omega * Theta * dS)
    eta = (fr * tht - chi * V) / Dl

    def shape(x, k=0):
        bb, ph, dph, ddph = cantilever_modes(x, L, m, n_modes)
        arr = {0: ph, 1: dph, 2: ddph}[k]
        return eta @ arr

    Q = P * tht + S * V
    return _make_response(omega, theta0, R, Q[2], Q[3], V, Q[1] - Q[0], shape)


# ---------------------------------------------------------------------------
# 6. Mean power delivered by the root
# ---------------------------------------------------------------------------
def mean_root_power_w(
    EI, m, L, Theta, Cp, R, omega, theta0, x1=0.0, x2=None, a=0.0, b=0.0, n_gauss=None, return_parts=False
):
    """Mean power [W] the pitching root delivers in steady state = mean dissipation:

        P = |V|^2/(2R) + 0.5 omega^2 [ a int m |w|^2 dx + b EI int |w''|^2 dx ]

    (mean of V^2/R, of a m w_t^2 and of the Kelvin-Voigt b EI (w_t'')^2), evaluated on the
    exact solution of :func:`harmonic_response_exact` by Gauss-Legendre quadrature on each
    segment (n_gauss points per segment, default 60 + 8 |beta| ell).
    With return_parts=True returns (total, electrical, mass_damping, stiffness_damping).
    """
    V, shape, nodes, x1, x2, segs = _exact_solution(EI, m, L, Theta, Cp, R, omega, theta0, x1, x2, a, b)
    Iw = 0.0
    Ik = 0.0
    for s in range(nodes.size - 1):
        ell = nodes[s + 1] - nodes[s]
        beta = abs(segs[s].q) ** 0.25
        ng = n_gauss or int(60 + 8 * beta * ell)
        g, wg = np.polynomial.legendre.leggauss(ng)
        xq = nodes[s] + 0.5 * ell * (g + 1.0)
        wq = 0.5 * ell * wg
        Iw += np.sum(wq * np.abs(shape(xq, 0)) ** 2)
        Ik += np.sum(wq * np.abs(shape(xq, 2)) ** 2)
    pe = _power(V, R)
    pa = 0.5 * omega**2 * a * m * Iw
    pb = 0.5 * omega**2 * b * EI * Ik
    tot = pe + pa + pb
    return (tot, pe, pa, pb) if return_parts else tot
