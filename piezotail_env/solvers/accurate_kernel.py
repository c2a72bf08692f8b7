"""Numba kernel of the ``accurate`` fidelity: one control interval of the geometrically nonlinear,
strongly coupled UVLM step in one call (docs/accurate.md).

Per step (new level n+1, root pitch given there):

1. the Newmark predictor q* = q_hat + dt^2/4 a^n (eq. 42 with a^{n+1} = a^n);
2. the lattice at (theta^{n+1}, q*) (the deflected, rotated plate: exact normals, body velocities),
   the influence matrix on the half span (span symmetry) and its LU factors, the wake's induced
   velocity at the collocation points and the bound legs' midpoints (the first wake ring exact,
   the rest coarsened into geometric groups, as in the medium fidelity), and the bound lattice's
   own induction at the midpoints per unit ring circulation;
3. at that geometry the circulation is linear in the new-level beam velocity,
   Gamma = gamma_0 + Z q_t (one LU solve per right-hand side), and the loads (Kutta-Joukowski on
   every leg, rho A dmu/dt n) are evaluated on the deflected lattice for any q_t at the cost of
   a few small products;
4. Newmark (eqs. 41-48, the circuit condensed) with the fluid load linearised as
   F ~ F(q_t*) - C_a (q_t - q_t*) - K_a (q - q*), C_a and K_a the linearised lattice's added
   damping and stiffness (:mod:`piezotail_env.fluid.linear.operators`), iterated (Anderson,
   depth 1) until the relative change of q is below the tolerance (eq. 51); each iteration costs
   one load evaluation and one 16 x 16 back substitution, no geometry;
5. accept: convect the prescribed wake, shed the trailing-edge row (Kutta), store Gamma.

The geometry is frozen at the predictor within the step: q^{n+1} - q* = dt^2/4 (a^{n+1} - a^n),
an O(dt^3) change whose effect on the loads is carried by K_a. Every work array is allocated once
per call, none per step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from piezotail_env.fluid.uvlm.kernels import (
    JIT_OPTIONS,
    coarse_wake_segments,
    induced_velocity,
    induced_velocity_single,
    influence_matrix,
    lattice_geometry,
    lattice_segments,
    leg_forces,
    near_wake_segments,
    ring_induction_matrix,
    wake_segments,
)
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

__all__ = [
    "N_OUT",
    "STATUS_CONVERGENCE",
    "STATUS_NONFINITE",
    "STATUS_OK",
    "run_interval",
    "wake_group_starts",
]

#: Columns of ``out``: thrust, lateral force, input power, fluid power, root torque, voltage,
#: Newton iterations, max |Gamma| of the wake.
N_OUT = 8
STATUS_OK = 0
STATUS_CONVERGENCE = 1
STATUS_NONFINITE = 2


@njit(**JIT_OPTIONS)
def wake_group_starts(count, row_m, offset_m, coarsening, out):
    """The coarsened far wake's group boundaries at ``count`` rings into ``out``; returns the number
    of boundaries. Group 0 is ring 1 alone; beyond it, a group starting at age m holds
    max(1, floor(coarsening (offset + m row) / row)) rings (``fluid.uvlm.wake.wake_groups``)."""
    out[0] = 0
    n = 1
    m = 0
    while m < count:
        size = max(1, int(math.floor(coarsening * (offset_m + m * row_m) / row_m)))
        m = min(count, m + size)
        out[n] = m
        n += 1
    if out[1] != 1:  # make ring 1 its own group
        for i in range(n, 1, -1):
            out[i] = out[i - 1]
        out[1] = 1
        n += 1
    return n


@njit(**JIT_OPTIONS)
def _mirror_add(half, src, sign, out):
    """out[p] += half[src[p]] with the y component times sign[p] (span symmetry)."""
    for p in range(out.shape[0]):
        h = src[p]
        out[p, 0] += half[h, 0]
        out[p, 1] += sign[p] * half[h, 1]
        out[p, 2] += half[h, 2]


@njit(**JIT_OPTIONS)
def _gather(points, idx, out):
    for p in range(idx.shape[0]):
        for d in range(3):
            out[p, d] = points[idx[p], d]


@njit(**JIT_OPTIONS)
def _split_far(fseg, ng, ny, g_split, fast_buf, slow_buf):
    """Split the coarsened far wake (``coarse_wake_segments`` order) at group ``g_split``: the
    spanwise lines 1..g_split and the streamwise legs of groups 1..g_split-1 (near the body) into
    ``fast``, the rest into ``slow``; returns the two C-contiguous (7, n) views."""
    n_sp = ng * ny
    a0 = g_split * ny  # spanwise segments in fast
    b0 = (g_split - 1) * (ny + 1)  # streamwise segments in fast
    n_st = (ng - 1) * (ny + 1)
    n_fast = a0 + b0
    n_slow = (n_sp - a0) + (n_st - b0)
    fast = fast_buf[: 7 * n_fast].reshape((7, n_fast))
    slow = slow_buf[: 7 * n_slow].reshape((7, n_slow))
    for d in range(7):
        k = 0
        for s in range(a0):
            fast[d, k] = fseg[d, s]
            k += 1
        for s in range(n_sp, n_sp + b0):
            fast[d, k] = fseg[d, s]
            k += 1
        k = 0
        for s in range(a0, n_sp):
            slow[d, k] = fseg[d, s]
            k += 1
        for s in range(n_sp + b0, n_sp + n_st):
            slow[d, k] = fseg[d, s]
            k += 1
    return fast, slow


@njit(**JIT_OPTIONS)
def _add_velocity(col, mids, seg, core2, single, seg_single, v_col, v_mid):
    """Add the velocity of the segments ``seg`` at the collocation points and the leg midpoints to
    ``v_col`` and ``v_mid``; with ``single`` in float32 (the segments rounded into the work buffer
    ``seg_single``, :func:`~piezotail_env.fluid.uvlm.kernels.induced_velocity_single`)."""
    if single:
        n = seg.shape[1]
        s32 = seg_single[: 7 * n].reshape((7, n))
        for d in range(7):
            for k in range(n):
                s32[d, k] = seg[d, k]
        induced_velocity_single(col, s32, core2, v_col)
        induced_velocity_single(mids, s32, core2, v_mid)
    else:
        induced_velocity(col, seg, core2, v_col)
        induced_velocity(mids, seg, core2, v_mid)


@njit(**JIT_OPTIONS)
def _velocity_of(col, mids, seg, core2, single, seg_single, v_col, v_mid):
    """:func:`_add_velocity` written into (not added to) ``v_col`` and ``v_mid``."""
    v_col[:, :] = 0.0
    v_mid[:, :] = 0.0
    _add_velocity(col, mids, seg, core2, single, seg_single, v_col, v_mid)


@njit(inline="always", **JIT_OPTIONS)
def _lagrange3(times, t):
    """The weights at time t of the quadratic through samples at times[0..2]."""
    t0 = times[0]
    t1 = times[1]
    t2 = times[2]
    l0 = (t - t1) * (t - t2) / ((t0 - t1) * (t0 - t2))
    l1 = (t - t0) * (t - t2) / ((t1 - t0) * (t1 - t2))
    l2 = (t - t0) * (t - t1) / ((t2 - t0) * (t2 - t1))
    return l0, l1, l2


@njit(**JIT_OPTIONS)
def _extrapolate(hist, times, t, out):
    """out += the quadratic through the three samples hist[0..2] (at times[0..2]) at time t."""
    l0, l1, l2 = _lagrange3(times, t)
    for p in range(out.shape[0]):
        for d in range(3):
            out[p, d] += l0 * hist[0, p, d] + l1 * hist[1, p, d] + l2 * hist[2, p, d]


# fmt: off
@njit(**JIT_OPTIONS)
def _loads(  # noqa: C901 - numba kernel: one flat pass over the lattice's legs and panels
    gh, col_src, verts, seg, nx, ny, vb_half, mid_src, mid_sign, v_wake_mid, speed, rho,
    theta_dot, v, n_vert, n_load, z0, z2, areas, load_pts, load_normals, g0, g1, c0, c1, c2,
    gam, gdot, vel, vmid_body, f_leg, wv, fz_sp, fz_st, fz_un, gen, tot,
):
    """Loads of the deflected lattice for the half-span circulation ``gh`` and beam velocity ``v``
    (the quantities of ``fluid.uvlm.loads.compute_loads``). Writes ``gam`` (K,), the generalized
    force ``gen`` and ``tot`` = (thrust, lateral force, M_y, fluid power, input power)."""
    k_tot = nx * ny
    n_dof = v.shape[0]
    for r in range(k_tot):
        gam[r] = gh[col_src[r]]
    lattice_segments(verts, gam.reshape((nx, ny)), seg)
    n_seg = seg.shape[1]
    n_span = (nx + 1) * ny
    # bound induction at the midpoints: evaluated half (rings folded), mirrored
    n_half = vb_half.shape[0]
    kh = vb_half.shape[2]
    for p in range(n_seg):
        h = mid_src[p]
        ux = 0.0
        uy = 0.0
        uz = 0.0
        for c in range(kh):
            g = gh[c]
            ux += vb_half[h, 0, c] * g
            uy += vb_half[h, 1, c] * g
            uz += vb_half[h, 2, c] * g
        vel[p, 0] = speed + v_wake_mid[p, 0] + ux
        vel[p, 1] = v_wake_mid[p, 1] + mid_sign[p] * uy
        vel[p, 2] = v_wake_mid[p, 2] + uz
    _ = n_half
    # body velocity of the vertices (theta_dot Y x r + w_t z_B), averaged onto the midpoints
    for i in range(nx + 1):
        wd = 0.0
        for d in range(n_dof):
            wd += n_vert[i, d] * v[d]
        wv[i] = wd
    for i in range(nx + 1):
        for j in range(ny):
            p = i * ny + j
            vx = 0.5 * theta_dot * (verts[i, j, 2] + verts[i, j + 1, 2]) + wv[i] * z0
            vz = -0.5 * theta_dot * (verts[i, j, 0] + verts[i, j + 1, 0]) + wv[i] * z2
            vmid_body[p, 0] = vx
            vmid_body[p, 1] = 0.0
            vmid_body[p, 2] = vz
    for i in range(nx):
        for j in range(ny + 1):
            p = n_span + i * (ny + 1) + j
            vx = 0.5 * theta_dot * (verts[i, j, 2] + verts[i + 1, j, 2]) + 0.5 * (wv[i] + wv[i + 1]) * z0
            vz = -0.5 * theta_dot * (verts[i, j, 0] + verts[i + 1, j, 0]) + 0.5 * (wv[i] + wv[i + 1]) * z2
            vmid_body[p, 0] = vx
            vmid_body[p, 1] = 0.0
            vmid_body[p, 2] = vz
    for p in range(n_seg):
        for d in range(3):
            vel[p, d] -= vmid_body[p, d]
    # the trailing legs of the last ring row are force-free (their vorticity is the wake's)
    te0 = nx * ny
    for j in range(ny):
        seg[6, te0 + j] = 0.0
    leg_forces(seg, vel, rho, f_leg)
    fx = 0.0
    fz = 0.0
    my = 0.0
    p_fluid = 0.0
    for i in range(nx):
        fz_sp[i] = 0.0
        fz_st[i] = 0.0
        fz_un[i] = 0.0
    fz_sp[nx] = 0.0
    for p in range(n_seg):
        fx += f_leg[p, 0]
        fz += f_leg[p, 2]
        mx = 0.5 * (seg[0, p] + seg[3, p])
        mz = 0.5 * (seg[2, p] + seg[5, p])
        my += mz * f_leg[p, 0] - mx * f_leg[p, 2]
        p_fluid -= f_leg[p, 0] * vmid_body[p, 0] + f_leg[p, 2] * vmid_body[p, 2]
        fzb = f_leg[p, 0] * z0 + f_leg[p, 2] * z2
        if p < n_span:
            fz_sp[p // ny] += fzb
        else:
            fz_st[(p - n_span) // (ny + 1)] += fzb
    # unsteady term rho A dmu/dt n at the panel centres (mu: mean of the two overlapping rings);
    # dGamma/dt by BDF2 (variable step: c0, c1, c2 of the new, last and previous levels)
    for r in range(k_tot):
        gdot[r] = c0 * gam[r] + c1 * g0[r] + c2 * g1[r]
    for i in range(nx):
        wl = 0.0
        for d in range(n_dof):
            wl += n_load[i, d] * v[d]
        for j in range(ny):
            r = i * ny + j
            mu = 0.5 * gdot[r]
            if i > 0:
                mu += 0.5 * gdot[r - ny]
            s = rho * areas[r] * mu
            fux = s * load_normals[r, 0]
            fuz = s * load_normals[r, 2]
            fx += fux
            fz += fuz
            my += load_pts[r, 2] * fux - load_pts[r, 0] * fuz
            vbx = theta_dot * load_pts[r, 2] + wl * z0
            vbz = -theta_dot * load_pts[r, 0] + wl * z2
            p_fluid -= fux * vbx + fuz * vbz
            fz_un[i] += fux * z0 + fuz * z2
    for d in range(n_dof):
        acc = 0.0
        for i in range(nx + 1):
            acc += n_vert[i, d] * fz_sp[i]
        for i in range(nx):
            acc += 0.5 * (n_vert[i, d] + n_vert[i + 1, d]) * fz_st[i] + n_load[i, d] * fz_un[i]
        gen[d] = acc
    tot[0] = -fx
    tot[1] = fz
    tot[2] = my
    tot[3] = p_fluid
    tot[4] = -my * theta_dot


@njit(**JIT_OPTIONS)
def run_interval(  # noqa: C901 - numba kernel: the whole control interval in one call on purpose
    theta, theta_dot, theta_ddot,               # (n_steps,) root pitch at the new levels
    dt, dt_prev, max_rows,                      # step, the step before the first, wake rows kept
    speed, rho, core2, tol, max_iter,           # scalars of the step
    x_vert, y_vert, x_col, y_mid, x_load, dx_panel, dy, n_stack, n_col, n_vert, n_load,  # stations
    col_eval, col_src, col_sign, mid_eval, mid_src, mid_sign, ring_seg, ring_sign,       # symmetry
    mass, c_tot, k_bend, k_geo, f_theta, bvec, has_circuit, theta_c, eta1, eta2, rot_inertia,  # beam
    c_a, k_a,                                   # the linearised lattice's added damping, stiffness
    coarsening, row_m, offset_m,                # far-wake coarsening
    geometry_passes, refresh_far,               # lattices per step (1: at the predictor only); far
                                                # wake re-evaluated on the last pass
    extrapolation,                              # predictor v* = v^n + e (v^n - v^{n-1}); 0 or 1
    slow_from_m, slow_every,                    # far wake beyond this distance sampled every n steps
    far_single,                                 # far wake (beyond ring 1) in float32
    slow_col, slow_mid, slow_t, slow_state, t_clock,  # its samples (3, ., 3), times, [count, age], t
    bound_every, aic_sampled, bound_hist, aic_hist, bound_t, bound_state,  # the lattice's self-
                                                # influence (body frame) sampled every n steps
    alpha_m, alpha_f, c_mech, mass_inv,         # generalized-alpha (0, 0 = trapezoidal), C, M^-1
    q, v, a, v_prev, volt, g0, g1, lines, wgam, head_count,  # state, advanced in place
    forcing, pitch_rate,                        # theta_tt f_theta + F, theta_t at level n (alpha)
    out, q_out, v_out,                          # (n_steps, N_OUT), (n_steps, n_dof) x 2
):
    """Advance ``len(theta)`` steps; returns (status, step index of a failure or -1)."""
    nx = x_col.shape[0]
    ny = y_mid.shape[0]
    k_tot = nx * ny
    n_dof = q.shape[0]
    kh = col_eval.shape[0]
    n_seg = (nx + 1) * ny + nx * (ny + 1)
    ph = mid_eval.shape[0]
    cap = lines.shape[0]
    # work arrays (allocated once per call)
    w = np.empty(n_stack.shape[0])
    verts = np.empty((nx + 1, ny + 1, 3))
    colloc = np.empty((k_tot, 3))
    normals = np.empty((k_tot, 3))
    areas = np.empty(k_tot)
    load_pts = np.empty((k_tot, 3))
    load_normals = np.empty((k_tot, 3))
    r_cross = np.empty((k_tot, 3))
    bn_theta = np.empty(k_tot)
    bn_q = np.empty((k_tot, n_dof))
    col_h = np.empty((kh, 3))
    nrm_h = np.empty((kh, 3))
    aic_rows = np.empty((kh, k_tot))
    aic_h = np.empty((kh, kh))
    piv = np.empty(kh, dtype=np.int64)
    gamma0 = np.empty(kh)
    zmat = np.empty((kh, n_dof))
    rhs_tmp = np.empty(kh)
    seg = np.empty((7, n_seg))
    mids = np.empty((n_seg, 3))
    mids_h = np.empty((ph, 3))
    vb_full = np.empty((ph, 3, k_tot))
    vb_half = np.empty((ph, 3, kh))
    vw_col_h = np.empty((kh, 3))
    vf_col_h = np.empty((kh, 3))
    vf_mid_h = np.empty((ph, 3))
    vw_mid_h = np.empty((ph, 3))
    vw_col = np.empty((k_tot, 3))
    vw_mid = np.empty((n_seg, 3))
    near = np.empty((7, 2 * ny + 1))
    far_buf = np.empty(7 * ((cap + 1) * ny + cap * (ny + 1)))
    fast_buf = np.empty(far_buf.shape[0])
    slow_buf = np.empty(far_buf.shape[0])
    far32 = np.empty(far_buf.shape[0], dtype=np.float32)  # the far wake rounded to float32
    vs_col = np.empty((kh, 3))
    vs_mid = np.empty((ph, 3))
    zeros_g = np.zeros((nx, ny))
    starts = np.empty(cap + 3, dtype=np.int64)
    gbar = np.empty((cap + 2, ny))
    gam = np.empty(k_tot)
    gdot = np.empty(k_tot)
    gh = np.empty(kh)
    vel = np.empty((n_seg, 3))
    vmid_body = np.empty((n_seg, 3))
    f_leg = np.empty((n_seg, 3))
    wv = np.empty(nx + 1)
    fz_sp = np.empty(nx + 1)
    fz_st = np.empty(nx)
    fz_un = np.empty(nx)
    gen = np.empty(n_dof)
    tot = np.empty(5)
    smat = np.empty((n_dof, n_dof))
    spiv = np.empty(n_dof, dtype=np.int64)
    q_hat = np.empty(n_dof)
    v_hat = np.empty(n_dof)
    q_star = np.empty(n_dof)
    q_it = np.empty(n_dof)
    v_it = np.empty(n_dof)
    q1 = np.empty(n_dof)
    v1 = np.empty(n_dof)
    a1 = np.empty(n_dof)
    rhs0 = np.empty(n_dof)
    f_prev = np.empty(n_dof)
    g_prev = np.empty(n_dof)
    f_k = np.empty(n_dof)
    kq = np.empty(n_dof)
    # Newmark's parameters of generalized-alpha (1/4 and 1/2 at alpha_m = alpha_f = 0;
    # structure/newmark.py) and the balance's old-level terms
    nm_gamma = 0.5 - alpha_m + alpha_f
    nm_beta = 0.25 * (1.0 - alpha_m + alpha_f) * (1.0 - alpha_m + alpha_f)
    damped = alpha_m != 0.0 or alpha_f != 0.0
    r_old = np.zeros(n_dof)
    a_eq = np.zeros(n_dof)
    for step in range(theta.shape[0]):
        # BDF2 coefficients for the steps h0 (previous) and dt (this one), omega = dt / h0
        om = dt / (dt_prev if step == 0 else dt)
        c0 = (1.0 + 2.0 * om) / ((1.0 + om) * dt)
        c1 = -(1.0 + om) / dt
        c2 = om * om / ((1.0 + om) * dt)
        th = theta[step]
        thd = theta_dot[step]
        thdd = theta_ddot[step]
        cos_t = math.cos(th)
        sin_t = math.sin(th)
        z0 = sin_t  # z_B = R_y(theta) (0, 0, 1)
        z2 = cos_t
        # 1. predictor
        for d in range(n_dof):
            q_hat[d] = q[d] + dt * v[d] + (0.5 - nm_beta) * dt * dt * a[d]
            v_hat[d] = v[d] + (1.0 - nm_gamma) * dt * a[d]
            # predictor from the (smooth) velocities: v* = v^n + e (v^n - v^{n-1}), q* = q^n +
            # dt/2 (v^n + v*), the trapezoidal q-update; the trapezoidal rule's accelerations carry
            # an undamped (-1)^n component and make a poor predictor
            v_pred = v[d] + extrapolation * (v[d] - v_prev[d])
            if extrapolation > 0.0:
                q_star[d] = q[d] + 0.5 * dt * (v[d] + v_pred)
                v_it[d] = v_pred
            else:
                q_star[d] = q_hat[d] + nm_beta * dt * dt * a[d]
                v_it[d] = v_hat[d] + nm_gamma * dt * a[d]
            q_it[d] = q_star[d]
        for gpass in range(geometry_passes):
            if gpass > 0:  # rebuild the lattice at the converged iterate
                for d in range(n_dof):
                    q_star[d] = q1[d]
            # 2. geometry at (theta, q*), influence matrix on the half span, LU
            for r in range(n_stack.shape[0]):
                acc = 0.0
                for d in range(n_dof):
                    acc += n_stack[r, d] * q_star[d]
                w[r] = acc
            lattice_geometry(cos_t, sin_t, x_vert, y_vert, x_col, y_mid, x_load, dx_panel, dy, w, n_col,
                             verts, colloc, normals, areas, load_pts, load_normals, r_cross, bn_theta, bn_q)
            _gather(colloc, col_eval, col_h)
            _gather(normals, col_eval, nrm_h)
            # the lattice's self-influence depends on the deflection only (the influence matrix is
            # rotation-invariant, the bound induction rotates with theta): exact at every step, or
            # sampled every bound_every steps and quadratic in time (body frame) between
            sampled = bound_every > 1 and gpass == 0
            exact = not sampled or bound_state[0] < 3 or bound_state[1] >= bound_every
            if exact or not aic_sampled:
                influence_matrix(verts, col_h, nrm_h, core2, aic_rows)
                for p in range(kh):
                    for c in range(kh):
                        aic_h[p, c] = 0.0
                    for r in range(k_tot):
                        aic_h[p, col_src[r]] += aic_rows[p, r]
            # bound segments (geometry) and their midpoints; the bound induction per unit ring
            lattice_segments(verts, zeros_g, seg)
            for s in range(n_seg):
                for d in range(3):
                    mids[s, d] = 0.5 * (seg[d, s] + seg[3 + d, s])
            _gather(mids, mid_eval, mids_h)
            if exact:
                ring_induction_matrix(mids_h, seg, ring_seg, ring_sign, core2, vb_full)
                for p in range(ph):
                    for d in range(3):
                        for c in range(kh):
                            vb_half[p, d, c] = 0.0
                        for r in range(k_tot):
                            vb_half[p, d, col_src[r]] += vb_full[p, d, r]
            if sampled:
                t_now_b = t_clock[0] + dt
                if exact:  # a new sample: the bound induction rotated back into the body frame
                    for m in range(2):
                        bound_t[m] = bound_t[m + 1]
                        bound_hist[m] = bound_hist[m + 1]
                        aic_hist[m] = aic_hist[m + 1]
                    for p in range(ph):
                        for c in range(kh):
                            bx = vb_half[p, 0, c]
                            bz = vb_half[p, 2, c]
                            bound_hist[2, p, 0, c] = cos_t * bx - sin_t * bz
                            bound_hist[2, p, 1, c] = vb_half[p, 1, c]
                            bound_hist[2, p, 2, c] = sin_t * bx + cos_t * bz
                    aic_hist[2] = aic_h
                    bound_t[2] = t_now_b
                    bound_state[0] = min(bound_state[0] + 1, 3)
                    bound_state[1] = 0
                else:
                    l0, l1, l2 = _lagrange3(bound_t, t_now_b)
                    for p in range(ph):
                        for c in range(kh):
                            bx = (l0 * bound_hist[0, p, 0, c] + l1 * bound_hist[1, p, 0, c]
                                  + l2 * bound_hist[2, p, 0, c])
                            by = (l0 * bound_hist[0, p, 1, c] + l1 * bound_hist[1, p, 1, c]
                                  + l2 * bound_hist[2, p, 1, c])
                            bz = (l0 * bound_hist[0, p, 2, c] + l1 * bound_hist[1, p, 2, c]
                                  + l2 * bound_hist[2, p, 2, c])
                            vb_half[p, 0, c] = cos_t * bx + sin_t * bz
                            vb_half[p, 1, c] = by
                            vb_half[p, 2, c] = -sin_t * bx + cos_t * bz
                    if aic_sampled:
                        for p in range(kh):
                            for c in range(kh):
                                aic_h[p, c] = (l0 * aic_hist[0, p, c] + l1 * aic_hist[1, p, c]
                                               + l2 * aic_hist[2, p, c])
            lu_factor(aic_h, piv)
            # wake velocity at the collocation points and the midpoints: the far wake once per
            # step (at the predictor's lattice), the segments touching the trailing edge every pass
            head = head_count[0]
            count = head_count[1]
            if gpass == 0 or (refresh_far and gpass == geometry_passes - 1):
                for p in range(kh):
                    for d in range(3):
                        vf_col_h[p, d] = 0.0
                for p in range(ph):
                    for d in range(3):
                        vf_mid_h[p, d] = 0.0
                if count > 1:
                    if coarsening > 0.0:
                        ng = wake_group_starts(count, row_m, offset_m, coarsening, starts) - 1
                        n_far = ng * ny + (ng - 1) * (ny + 1)
                        fseg = far_buf[: 7 * n_far].reshape((7, n_far))
                        coarse_wake_segments(lines, wgam, head, starts[: ng + 1], gbar[:ng], fseg)
                        # groups beyond slow_from_m behind the last collocation point: their velocity
                        # at the body is smooth in time, sampled every slow_every steps (quadratic)
                        g_split = ng
                        if slow_every > 1:
                            for g in range(1, ng):
                                if offset_m + starts[g] * row_m >= slow_from_m:
                                    g_split = g
                                    break
                        if g_split < ng:
                            fast, slow = _split_far(fseg, ng, ny, g_split, fast_buf, slow_buf)
                            _add_velocity(col_h, mids_h, fast, core2, far_single, far32, vf_col_h, vf_mid_h)
                            t_now = t_clock[0] + dt
                            n_have = slow_state[0]
                            sample = n_have < 3 or slow_state[1] >= slow_every
                            if gpass > 0:  # the refresh pass: exact at the converged lattice; a
                                # sample taken this step (pass 0) is replaced, the history kept
                                _velocity_of(col_h, mids_h, slow, core2, far_single, far32, vs_col, vs_mid)
                                if slow_state[1] == 0 and slow_t[2] == t_now:
                                    slow_col[2] = vs_col
                                    slow_mid[2] = vs_mid
                                for p in range(kh):
                                    for d in range(3):
                                        vf_col_h[p, d] += vs_col[p, d]
                                for p in range(ph):
                                    for d in range(3):
                                        vf_mid_h[p, d] += vs_mid[p, d]
                            elif sample:
                                _velocity_of(col_h, mids_h, slow, core2, far_single, far32, vs_col, vs_mid)
                                for m in range(2):
                                    slow_t[m] = slow_t[m + 1]
                                    for p in range(kh):
                                        for d in range(3):
                                            slow_col[m, p, d] = slow_col[m + 1, p, d]
                                    for p in range(ph):
                                        for d in range(3):
                                            slow_mid[m, p, d] = slow_mid[m + 1, p, d]
                                slow_t[2] = t_now
                                slow_col[2] = vs_col
                                slow_mid[2] = vs_mid
                                slow_state[0] = min(n_have + 1, 3)
                                slow_state[1] = 0
                                for p in range(kh):
                                    for d in range(3):
                                        vf_col_h[p, d] += vs_col[p, d]
                                for p in range(ph):
                                    for d in range(3):
                                        vf_mid_h[p, d] += vs_mid[p, d]
                            else:
                                _extrapolate(slow_col, slow_t, t_now, vf_col_h)
                                _extrapolate(slow_mid, slow_t, t_now, vf_mid_h)
                        else:
                            slow_state[0] = 0  # no slow part now: its samples are stale
                            _add_velocity(col_h, mids_h, fseg, core2, far_single, far32, vf_col_h, vf_mid_h)
                    else:
                        n_far = (count + 1) * ny + count * (ny + 1) - (2 * ny + 1)
                        fseg = far_buf[: 7 * n_far].reshape((7, n_far))
                        wake_segments(verts[nx], lines, wgam, head, count, near, fseg)
                        _add_velocity(col_h, mids_h, fseg, core2, far_single, far32, vf_col_h, vf_mid_h)
            for p in range(kh):
                for d in range(3):
                    vw_col_h[p, d] = vf_col_h[p, d]
            for p in range(ph):
                for d in range(3):
                    vw_mid_h[p, d] = vf_mid_h[p, d]
            if count > 0:
                near_wake_segments(verts[nx], lines, wgam, head, count, near)
                induced_velocity(col_h, near, core2, vw_col_h)
                induced_velocity(mids_h, near, core2, vw_mid_h)
            vw_col[:, :] = 0.0
            vw_mid[:, :] = 0.0
            _mirror_add(vw_col_h, col_src, col_sign, vw_col)
            _mirror_add(vw_mid_h, mid_src, mid_sign, vw_mid)
            # 3. Gamma_half = gamma0 + Z q_t (no-penetration rhs, eq. of UVLMSolver.rhs, half rows)
            for p in range(kh):
                r = col_eval[p]
                vn = vw_col[r, 0] * normals[r, 0] + vw_col[r, 1] * normals[r, 1]
                vn += vw_col[r, 2] * normals[r, 2]
                gamma0[p] = -speed * normals[r, 0] - vn + thd * bn_theta[r]
            lu_solve(aic_h, piv, gamma0)
            for d in range(n_dof):
                for p in range(kh):
                    rhs_tmp[p] = bn_q[col_eval[p], d]
                lu_solve(aic_h, piv, rhs_tmp)
                for p in range(kh):
                    zmat[p, d] = rhs_tmp[p]
            # 4. Newmark matrix S = M + dt/2 (C + C_a) + dt^2/4 (K(theta_t) + K_a), factored once
            for i in range(n_dof):
                kq[i] = 0.0
                for j in range(n_dof):
                    kk = k_bend[i, j] + thd * thd * k_geo[i, j] + k_a[i, j]
                    smat[i, j] = (1.0 - alpha_m) * mass[i, j] + (1.0 - alpha_f) * (
                        nm_gamma * dt * (c_tot[i, j] + c_a[i, j]) + nm_beta * dt * dt * kk)
                    kq[i] += k_a[i, j] * q_star[j]
            if n_dof:
                lu_factor(smat, spiv)
            # the load-independent part of the Newmark right-hand side (eq. 41 with the circuit)
            bv0 = 0.0
            for d in range(n_dof):
                bv0 += bvec[d] * v[d]
            for i in range(n_dof):
                acc = thdd * f_theta[i]
                for j in range(n_dof):
                    kk = k_bend[i, j] + thd * thd * k_geo[i, j] + k_a[i, j]
                    acc -= (c_tot[i, j] + c_a[i, j]) * v_hat[j] + kk * q_hat[j]
                if has_circuit:
                    acc += circuit_history(volt[0], bv0, theta_c, eta1, eta2) * bvec[i]
                rhs0[i] = (1.0 - alpha_f) * (acc + kq[i])
            if damped:  # the old level's share of the balance: - alpha_f R^n - alpha_m M a^n
                add_old_level_share(q, v, a, volt[0], forcing, mass, c_mech, k_bend, k_geo, pitch_rate[0],
                                    theta_c, bvec, has_circuit, alpha_m, alpha_f, r_old, rhs0)
            iters = 0
            residual = math.inf
            have_prev = False
            for it in range(max_iter):
                iters = it + 1
                for p in range(kh):
                    acc = gamma0[p]
                    for d in range(n_dof):
                        acc += zmat[p, d] * v_it[d]
                    gh[p] = acc
                _loads(gh, col_src, verts, seg, nx, ny, vb_half, mid_src, mid_sign, vw_mid, speed, rho, thd,
                       v_it, n_vert, n_load, z0, z2, areas, load_pts, load_normals, g0, g1, c0, c1, c2,
                       gam, gdot, vel, vmid_body, f_leg, wv, fz_sp, fz_st, fz_un, gen, tot)
                if n_dof == 0:
                    residual = 0.0
                    break
                for i in range(n_dof):
                    acc = gen[i]
                    for j in range(n_dof):
                        acc += c_a[i, j] * v_it[j]
                    a1[i] = rhs0[i] + (1.0 - alpha_f) * acc
                lu_solve(smat, spiv, a1)
                num = 0.0
                den = 0.0
                for d in range(n_dof):
                    q1[d] = q_hat[d] + nm_beta * dt * dt * a1[d]
                    v1[d] = v_hat[d] + nm_gamma * dt * a1[d]
                    f_k[d] = q1[d] - q_it[d]
                    num += f_k[d] * f_k[d]
                    den += q1[d] * q1[d]
                residual = math.sqrt(num) / max(math.sqrt(den), 1e-300)
                if not math.isfinite(residual):
                    break
                if residual <= tol:
                    break
                # Anderson acceleration (depth 1) of the linearly converging iteration
                alpha = 0.0
                if have_prev:
                    dd = 0.0
                    df = 0.0
                    for d in range(n_dof):
                        e = f_k[d] - f_prev[d]
                        dd += e * e
                        df += e * f_k[d]
                    if dd > 0.0:
                        alpha = df / dd
                for d in range(n_dof):
                    qn = q1[d] - alpha * (q1[d] - g_prev[d]) if have_prev else q1[d]
                    g_prev[d] = q1[d]
                    f_prev[d] = f_k[d]
                    q_it[d] = qn
                    v_it[d] = v_hat[d] + (nm_gamma / (nm_beta * dt)) * (qn - q_hat[d])
                have_prev = True
        if not math.isfinite(residual) or not math.isfinite(tot[0]):
            return STATUS_NONFINITE, step
        if residual > tol:
            return STATUS_CONVERGENCE, step
        # 5. accept: circuit, root torque, wake, history
        for i in range(n_dof):  # the level's forcing: theta_tt f_theta + the linearised load
            acc = thdd * f_theta[i] + gen[i]
            for j in range(n_dof):
                acc += c_a[i, j] * (v_it[j] - v1[j]) - k_a[i, j] * (q1[j] - q_star[j])
            forcing[i] = acc
        pitch_rate[0] = thd
        if n_dof:
            bv1 = 0.0
            for d in range(n_dof):
                bv1 += bvec[d] * (v1[d] + v[d])
            volt[0] = circuit_voltage(volt[0], bv1, theta_c, eta1, eta2) if has_circuit else 0.0
            for d in range(n_dof):
                v_prev[d] = v[d]
                q[d] = q1[d]
                v[d] = v1[d]
                a[d] = a1[d]
        # root torque (NewmarkIntegrator.root_torque, with the acceleration that balances eq. 38
        # at this level) minus the fluid moment M_y
        if damped:
            balance_residual(q, v, volt[0], forcing, c_mech, k_bend, k_geo, thd, theta_c, bvec, has_circuit,
                             r_old)
            equilibrium_acceleration(mass_inv, r_old, a_eq)
            torque = root_torque(q, v, a_eq, k_geo, f_theta, rot_inertia, thd, thdd) - tot[2]
        else:
            torque = root_torque(q, v, a, k_geo, f_theta, rot_inertia, thd, thdd) - tot[2]
        # prescribed wake: every line moves U dt; the trailing leg line is shed
        for m in range(count):
            slot = (head - m + cap) % cap
            for j in range(ny + 1):
                lines[slot, j, 0] += speed * dt
        head = (head + 1) % cap
        for j in range(ny + 1):
            lines[head, j, 0] = verts[nx, j, 0] + speed * dt
            lines[head, j, 1] = verts[nx, j, 1]
            lines[head, j, 2] = verts[nx, j, 2]
        for j in range(ny):
            wgam[head, j] = gam[(nx - 1) * ny + j]
        count = min(count + 1, max_rows)
        slow_state[1] += 1
        bound_state[1] += 1
        t_clock[0] += dt
        head_count[0] = head
        head_count[1] = count
        gmax = 0.0
        for m in range(count):
            slot = (head - m + cap) % cap
            for j in range(ny):
                gmax = max(gmax, abs(wgam[slot, j]))
        for r in range(k_tot):
            g1[r] = g0[r]
            g0[r] = gam[r]
        out[step, 0] = tot[0]
        out[step, 1] = tot[1]
        out[step, 2] = tot[4]
        out[step, 3] = tot[3]
        out[step, 4] = torque
        out[step, 5] = volt[0]
        out[step, 6] = iters
        out[step, 7] = gmax
        for d in range(n_dof):
            q_out[step, d] = q[d]
            v_out[step, d] = v[d]
    return STATUS_OK, -1
# fmt: on
