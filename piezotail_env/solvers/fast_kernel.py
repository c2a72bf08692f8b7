"""Numba kernel of the FAST fidelity: many coupled steps in one call (no Python, no allocation).

See :mod:`piezotail_env.solvers.fast` and ``docs/fast.md`` for the model. The kernel reproduces
:meth:`piezotail_env.solvers.fast.FastCoupledSolver.step` to round-off; all work arrays are owned by the
caller (:class:`~piezotail_env.solvers.fast.FastCoupledSolver` keeps them), so a call allocates nothing.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from piezotail_env.jit import JIT_OPTIONS
from piezotail_env.structure.newmark_kernels import (
    add_old_level_share,
    balance_residual,
    circuit_history,
    circuit_voltage,
    equilibrium_acceleration,
    lu_factor,
    lu_solve,
    root_torque,
)

__all__ = ["run_interval", "N_OUT"]

#: Columns of the per-step output array ``out`` of :func:`run_interval`:
#: thrust, lateral force, input power, fluid power, root torque, voltage.
N_OUT = 6


# fmt: off
@njit(**JIT_OPTIONS)
def run_interval(  # noqa: C901 - numba kernel: one flat loop nest on purpose (no calls or allocation per step)
    theta, theta_dot, theta_ddot,          # (n_steps,) root pitch at the new levels
    dt, has_circuit, theta_c, eta1, eta2,  # scalars of the step and circuit
    s0, k_g, c_tot, k_tot0, f_theta, bvec,  # Newmark: S0, K_G, C + C_e + C_a, K_E + K_a, f_theta, B
    pz_theta, pz_thetad, pz_wake, q_hist,  # generalized force: P g_theta, P g_thetad, P (n x K), Q
    g_theta, g_thetad, z_q, z_v,           # Gamma = g_theta th + g_thetad thd - gW + Zq q + Zv v
    g_start, g_centre,                     # wake groups: start ages (ng+1,), mean ages (ng,)
    wake_a, wake_b,                        # (ng, nyh, 2Kh): [A0^-1 W ; Vw] fit per group, half span
    vb, span_len, x_span, n_span, area, x_load, n_load, dn_load,  # load operators
    rho, speed, rot_inertia,
    alpha_m, alpha_f, mass, mass_inv,      # generalized-alpha (0, 0 = trapezoidal), M, M^-1
    c_mech, k_bend, c_a, k_a,              # C, K_E, the fluid's C_a, K_a
    q, v, a, volt,                         # beam state (in/out), volt (1,)
    forcing, pitch_rate,                   # theta_tt f_theta + F, theta_t at level n (in/out, alpha)
    g0, g1, gw, head,                      # Gamma^n, Gamma^{n-1}, wake ring buffer (cap, ny), head (1,)
    w_rhs, w_s, w_x, w_cn, w_gam, w_wk, w_qh, w_vh, w_wkh,  # work arrays
    out, q_out, v_out,                     # (n_steps, N_OUT), (n_steps, n_dof) x 2
):
    # fmt: on
    """Advance ``len(theta)`` coupled steps of the fast model in place (see docs/fast.md).

    Per step: the wake product on the half span, the circulation c_n at q = q_dot = 0, one Newmark
    step with the fluid's K_a, C_a folded in (S = S0 + dt^2/4 theta_dot^2 K_G, Gaussian
    elimination), the circuit update (eq. 36), Gamma^{n+1}, the loads (first-order F_Z, M_Y;
    second-order thrust and powers), then the Gamma history and the shed row. The state arrays
    (q, v, a, volt, g0, g1, gw, head) are updated in place; ``out`` gets one row per step.
    """
    n_steps = theta.shape[0]
    nd = q.shape[0]
    w_piv = np.empty(nd, dtype=np.int64)  # pivots of the effective matrix (one small array per call)
    w_f = np.empty(nd)  # theta_tt f_theta + the fluid load's state-independent part
    # Newmark's parameters of generalized-alpha (1/4 and 1/2 at alpha_m = alpha_f = 0;
    # structure/newmark.py) and the balance's old-level terms
    nm_gamma = 0.5 - alpha_m + alpha_f
    nm_beta = 0.25 * (1.0 - alpha_m + alpha_f) * (1.0 - alpha_m + alpha_f)
    damped = alpha_m != 0.0 or alpha_f != 0.0
    r_old = np.zeros(nd)
    a_eq = np.zeros(nd)
    kk = g0.shape[0]
    cap = gw.shape[0]
    ny = gw.shape[1]
    nx = kk // ny
    for st in range(n_steps):
        th = theta[st]
        thd = theta_dot[st]
        thdd = theta_ddot[st]
        # wake part of [Gamma ; V_z(legs)] on the half span (the problem is symmetric in y:
        # wake_a, wake_b have the mirror columns folded in and only the rows j < nyh), then mirrored
        nyh = wake_a.shape[1]
        two_kh = wake_a.shape[2]
        for r in range(two_kh):
            w_wkh[r] = 0.0
        hd = head[0]
        for g in range(wake_a.shape[0]):
            m0 = g_start[g]
            m1 = g_start[g + 1]
            mc = g_centre[g]
            for j in range(nyh):
                sum0 = 0.0
                sum1 = 0.0
                for m in range(m0, m1):
                    gm = gw[(hd - m + cap) % cap, j]
                    sum0 += gm
                    sum1 += gm * (m - mc)
                if m1 - m0 == 1:
                    for r in range(two_kh):
                        w_wkh[r] += sum0 * wake_a[g, j, r]
                else:
                    for r in range(two_kh):
                        w_wkh[r] += sum0 * wake_a[g, j, r] + sum1 * wake_b[g, j, r]
        kh = two_kh // 2
        for i in range(nx):
            for j in range(ny):
                jj = j if j < nyh else ny - 1 - j
                w_wk[i * ny + j] = w_wkh[i * nyh + jj]
                w_wk[kk + i * ny + j] = w_wkh[kh + i * nyh + jj]
        # c_n: circulation at q = q_dot = 0
        for r in range(kk):
            w_cn[r] = th * g_theta[r] + thd * g_thetad[r] - w_wk[r]
        # Newmark step with the fluid folded in
        if nd > 0:
            for i in range(nd):
                w_qh[i] = q[i] + dt * v[i] + (0.5 - nm_beta) * dt * dt * a[i]
                w_vh[i] = v[i] + (1.0 - nm_gamma) * dt * a[i]
            thd2 = thd * thd
            for i in range(nd):
                acc = thdd * f_theta[i]
                # fluid load f = P c_n + Q (-4 G^n + G^{n-1})
                acc += th * pz_theta[i] + thd * pz_thetad[i]
                for r in range(kk):
                    acc += -pz_wake[i, r] * w_wk[r] + q_hist[i, r] * (-4.0 * g0[r] + g1[r])
                w_f[i] = acc
                for j in range(nd):
                    acc -= c_tot[i, j] * w_vh[j] + (k_tot0[i, j] + thd2 * k_g[i, j]) * w_qh[j]
                w_rhs[i] = acc
                for j in range(nd):
                    w_s[i, j] = s0[i, j] + (1.0 - alpha_f) * nm_beta * dt * dt * thd2 * k_g[i, j]
            if has_circuit:
                bv0 = 0.0
                for i in range(nd):
                    bv0 += bvec[i] * v[i]
                hist = circuit_history(volt[0], bv0, theta_c, eta1, eta2)
                for i in range(nd):
                    w_rhs[i] += hist * bvec[i]
            for i in range(nd):
                w_rhs[i] *= 1.0 - alpha_f
            if damped:  # the old level's share of the balance: - alpha_f R^n - alpha_m M a^n
                add_old_level_share(q, v, a, volt[0], forcing, mass, c_mech, k_bend, k_g, pitch_rate[0],
                                    theta_c, bvec, has_circuit, alpha_m, alpha_f, r_old, w_rhs)
            lu_factor(w_s, w_piv)
            for i in range(nd):
                w_x[i] = w_rhs[i]
            lu_solve(w_s, w_piv, w_x)
            bv = 0.0
            for i in range(nd):
                bv += bvec[i] * (v[i] + w_vh[i] + nm_gamma * dt * w_x[i])  # B . (v1 + v0)
            for i in range(nd):
                q[i] = w_qh[i] + nm_beta * dt * dt * w_x[i]
                v[i] = w_vh[i] + nm_gamma * dt * w_x[i]
                a[i] = w_x[i]
            if has_circuit:
                volt[0] = circuit_voltage(volt[0], bv, theta_c, eta1, eta2)
            for i in range(nd):  # the level's forcing theta_tt f_theta + F, F = f - C_a v - K_a q
                acc = w_f[i]
                for j in range(nd):
                    acc -= c_a[i, j] * v[j] + k_a[i, j] * q[j]
                forcing[i] = acc
        pitch_rate[0] = thd
        # circulation at the new level
        for r in range(kk):
            acc = w_cn[r]
            for i in range(nd):
                acc += z_q[r, i] * q[i] + z_v[r, i] * v[i]
            w_gam[r] = acc
        # loads
        fz = 0.0
        fx = 0.0
        my = 0.0
        pfl = 0.0
        for i in range(nx):
            wdot = 0.0
            for d in range(nd):
                wdot += n_span[i, d] * v[d]
            vbody = -x_span[i] * thd + wdot
            for j in range(ny):
                r = i * ny + j
                gnet = w_gam[r]
                if i > 0:
                    gnet -= w_gam[r - ny]
                vz = w_wk[kk + r] - vbody
                for c in range(kk):
                    vz += vb[r, c] * w_gam[c]
                f_z = rho * speed * gnet * span_len[j]
                fz += f_z
                fx -= rho * gnet * span_len[j] * vz
                my -= x_span[i] * f_z
                pfl -= f_z * vbody
        for i in range(nx):
            wdot = 0.0
            slope = -th
            for d in range(nd):
                wdot += n_load[i, d] * v[d]
                slope += dn_load[i, d] * q[d]
            vbody = -x_load[i] * thd + wdot
            for j in range(ny):
                r = i * ny + j
                mu = 0.5 * (3.0 * w_gam[r] - 4.0 * g0[r] + g1[r])
                if i > 0:
                    mu += 0.5 * (3.0 * w_gam[r - ny] - 4.0 * g0[r - ny] + g1[r - ny])
                f_z = rho * area[r] * mu / (2.0 * dt)
                fz += f_z
                fx -= f_z * slope
                my -= x_load[i] * f_z
                pfl -= f_z * vbody
        # root torque (NewmarkIntegrator.root_torque, with the acceleration that balances eq. 38
        # at this level) minus the fluid moment
        if damped and nd > 0:
            balance_residual(q, v, volt[0], forcing, c_mech, k_bend, k_g, thd, theta_c, bvec, has_circuit,
                             r_old)
            equilibrium_acceleration(mass_inv, r_old, a_eq)
            torque = root_torque(q, v, a_eq, k_g, f_theta, rot_inertia, thd, thdd)
        else:
            torque = root_torque(q, v, a, k_g, f_theta, rot_inertia, thd, thdd)
        torque -= my
        out[st, 0] = -fx
        out[st, 1] = fz
        out[st, 2] = -my * thd
        out[st, 3] = pfl
        out[st, 4] = torque
        out[st, 5] = volt[0]
        for i in range(nd):
            q_out[st, i] = q[i]
            v_out[st, i] = v[i]
        # accept: Gamma history and shed the trailing-edge row
        for r in range(kk):
            g1[r] = g0[r]
            g0[r] = w_gam[r]
        hd = (hd + 1) % cap
        head[0] = hd
        for j in range(ny):
            gw[hd, j] = w_gam[(nx - 1) * ny + j]
