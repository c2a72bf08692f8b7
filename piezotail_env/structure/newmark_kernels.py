"""The Newmark step's building blocks for the numba interval kernels (``solvers.fast_kernel``,
``solvers.accurate_kernel``), written once: the dense LU used for the effective matrix, the
circuit terms of eqs. 36 and 41, and the root torque. Their Python reference is
:class:`piezotail_env.structure.newmark.NewmarkIntegrator` (tested against it,
tests/test_newmark_kernels.py)."""

from __future__ import annotations

from numba import njit

from piezotail_env.jit import JIT_OPTIONS

__all__ = [
    "balance_residual",
    "circuit_history",
    "circuit_voltage",
    "equilibrium_acceleration",
    "add_old_level_share",
    "lu_factor",
    "lu_solve",
    "root_torque",
]


@njit(**JIT_OPTIONS)
def lu_factor(a, piv):
    """In-place LU with partial pivoting of the square ``a``; row swaps in ``piv``."""
    n = a.shape[0]
    for k in range(n):
        p = k
        best = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > best:
                best = abs(a[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                t = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = t
        inv = 1.0 / a[k, k]
        for i in range(k + 1, n):
            a[i, k] *= inv
            f = a[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= f * a[k, j]


@njit(**JIT_OPTIONS)
def lu_solve(lu, piv, b):
    """Solve in place: ``b`` <- A^-1 b with the factors of :func:`lu_factor`."""
    n = lu.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            t = b[k]
            b[k] = b[p]
            b[p] = t
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= lu[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= lu[i, j] * b[j]
        b[i] = acc / lu[i, i]


@njit(inline="always", **JIT_OPTIONS)
def circuit_history(volt0, bv0, theta_c, eta1, eta2):
    """The coefficient of B in eq. 41's history load: Theta (eta2/eta1) V^n - Theta^2/(2 eta1) B.v^n."""
    return theta_c * eta2 / eta1 * volt0 - theta_c * theta_c / (2.0 * eta1) * bv0


@njit(inline="always", **JIT_OPTIONS)
def circuit_voltage(volt0, bv_sum, theta_c, eta1, eta2):
    """V^{n+1} = -(eta2/eta1) V^n + Theta/(2 eta1) B.(v^{n+1} + v^n) (eq. 36), bv_sum = B.(v1 + v0)."""
    return -eta2 / eta1 * volt0 + theta_c / (2.0 * eta1) * bv_sum


@njit(**JIT_OPTIONS)
def root_torque(q, v, a, k_geo, f_theta, rot_inertia, theta_dot, theta_ddot):
    """The torque the root applies about +y from the tail's inertia and elasticity (N m):
    theta_tt (I_0 - q K_G q) - 2 theta_t (q K_G q_t) - f_theta . q_tt
    (``NewmarkIntegrator.root_torque``; the fluid's moment is subtracted by the caller)."""
    n = q.shape[0]
    qkq = 0.0
    qkv = 0.0
    fa = 0.0
    for i in range(n):
        sq = 0.0
        sv = 0.0
        for j in range(n):
            sq += k_geo[i, j] * q[j]
            sv += k_geo[i, j] * v[j]
        qkq += q[i] * sq
        qkv += q[i] * sv
        fa += f_theta[i] * a[i]
    return theta_ddot * (rot_inertia - qkq) - 2.0 * theta_dot * qkv - fa


@njit(**JIT_OPTIONS)
def balance_residual(q, v, volt, forcing, c_mech, k_bend, k_geo, theta_dot, theta_c, bvec, has_circuit, out):
    """R = C v + K(theta_t) q + Theta V B - forcing at one level (the generalized-alpha balance of
    ``structure.newmark``), written into ``out``."""
    n = q.shape[0]
    thd2 = theta_dot * theta_dot
    for i in range(n):
        acc = -forcing[i]
        if has_circuit:
            acc += theta_c * volt * bvec[i]
        for j in range(n):
            acc += c_mech[i, j] * v[j] + (k_bend[i, j] + thd2 * k_geo[i, j]) * q[j]
        out[i] = acc


@njit(**JIT_OPTIONS)
def equilibrium_acceleration(mass_inv, residual, out):
    """q_tt = -M^-1 R: the acceleration that satisfies eq. 38 at the level of R
    (``NewmarkIntegrator.equilibrium_acceleration``)."""
    n = residual.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc -= mass_inv[i, j] * residual[j]
        out[i] = acc


@njit(**JIT_OPTIONS)
def add_old_level_share(q, v, a, volt, forcing, mass, c_mech, k_bend, k_geo, theta_dot, theta_c, bvec,
                        has_circuit, alpha_m, alpha_f, r_work, rhs):  # fmt: skip
    """rhs += -alpha_f R^n - alpha_m M a^n: the old level's part of the generalized-alpha balance
    (``structure.newmark``), R^n from :func:`balance_residual` (into ``r_work``)."""
    balance_residual(
        q, v, volt, forcing, c_mech, k_bend, k_geo, theta_dot, theta_c, bvec, has_circuit, r_work
    )
    n = q.shape[0]
    for i in range(n):
        acc = -alpha_f * r_work[i]
        for j in range(n):
            acc -= alpha_m * mass[i, j] * a[j]
        rhs[i] += acc
