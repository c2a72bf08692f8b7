"""Slow, obviously correct numpy twins of the UVLM kernels (for tests only).

Each function follows the textbook formula ring by ring and leg by leg, without the unique-segment
bookkeeping, the ring buffer or the branch-free tricks of ``piezotail_env.fluid.uvlm.kernels``.
"""

from __future__ import annotations

import numpy as np

from piezotail_env.solvers.fast import FastCoupledSolver
from piezotail_env.solvers.reference import StepRecord


def segment_velocity(p, a, b, gamma=1.0, core=0.0):
    """Biot-Savart velocity at points p (..., 3) of a straight segment a -> b (Katz & Plotkin
    eq. 10.115), with the algebraic core: 1/h -> h / (h^2 + core^2). Zero on the segment's line."""
    p = np.asarray(p, dtype=np.float64)
    r1 = p - a
    r2 = p - b
    r0 = np.asarray(b, dtype=np.float64) - a
    cr = np.cross(r1, r2)
    cr2 = np.sum(cr * cr, axis=-1)
    n1 = np.linalg.norm(r1, axis=-1)
    n2 = np.linalg.norm(r2, axis=-1)
    r0sq = np.sum(r0 * r0, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = (np.sum(r0 * r1, axis=-1) / n1 - np.sum(r0 * r2, axis=-1) / n2) / (cr2 + core**2 * r0sq)
        v = gamma / (4.0 * np.pi) * cr * k[..., None]
    bad = (cr2 <= 1e-24 * r0sq * (n1**2 + n2**2)) | (n1 == 0) | (n2 == 0)
    v[bad] = 0.0
    return v


def ring_corners(verts, i, j):
    """Corners of ring (i, j) in circulation order: (i,j) -> (i,j+1) -> (i+1,j+1) -> (i+1,j)."""
    return [verts[i, j], verts[i, j + 1], verts[i + 1, j + 1], verts[i + 1, j]]


def ring_velocity(p, corners, gamma=1.0, core=0.0):
    """Velocity at p of one vortex ring (sum of its four legs)."""
    v = np.zeros(np.shape(p), dtype=np.float64)
    for k in range(4):
        v += segment_velocity(p, corners[k], corners[(k + 1) % 4], gamma, core)
    return v


def lattice_velocity(p, verts, gamma, core=0.0):
    """Velocity at points p (P, 3) of a lattice of rings (R+1, C+1, 3) with strengths (R, C)."""
    v = np.zeros((len(p), 3))
    for i in range(gamma.shape[0]):
        for j in range(gamma.shape[1]):
            v += ring_velocity(p, ring_corners(verts, i, j), gamma[i, j], core)
    return v


def influence_matrix(verts, colloc, normals, core=0.0):
    """a[k, l] = (velocity of ring l, unit strength, at collocation k) . n_k."""
    nr, nc = verts.shape[0] - 1, verts.shape[1] - 1
    a = np.zeros((len(colloc), nr * nc))
    for i in range(nr):
        for j in range(nc):
            v = ring_velocity(colloc, ring_corners(verts, i, j), 1.0, core)
            a[:, i * nc + j] = np.sum(v * normals, axis=1)
    return a


def kutta_joukowski_total(verts, gamma, velocity_fn, rho):
    """Total KJ force of a lattice, ring by ring and leg by leg: sum rho Gamma_ring (V(mid) x dl),
    V evaluated by ``velocity_fn`` at each leg's midpoint (shared legs are visited twice)."""
    f = np.zeros(3)
    for i in range(gamma.shape[0]):
        for j in range(gamma.shape[1]):
            c = ring_corners(verts, i, j)
            for k in range(4):
                a, b = c[k], c[(k + 1) % 4]
                v = velocity_fn(0.5 * (a + b)[None, :])[0]
                f += rho * gamma[i, j] * np.cross(v, b - a)
    return f


def rotation_y(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def lumped_vortex_2d_pitch(
    k,
    n_panels,
    steps_per_period,
    shed_offset_dx=None,
    shed_offset_dt=0.5,
    wake_chords=20.0,
    periods=4,
    amp=1e-2,
):
    """Independent 2D discrete-vortex twin of the UVLM (a plate of unit chord in a unit stream,
    pitching alpha = amp sin(omega t) about its leading edge, linearised: plate and wake on the
    axis). Bound point vortices at the panel quarter chords, collocation at three quarters, Kelvin
    sheds a point vortex per step at c + delta (delta = shed_offset_dx * dx if given, else
    shed_offset_dt * U dt), wake convected with U, truncated after ``wake_chords``. Lift per unit
    span from the pressure jump rho (U gamma + d mu / dt), mu at the panel centres (the UVLM's
    midpoint form), BDF2 in time. Returns the complex lift coefficient per unit pitch amplitude
    (C_L = L / (1/2 rho U^2 c), phase relative to alpha), to compare with Theodorsen."""
    k = float(k)
    om = 2.0 * k
    dt = 2.0 * np.pi / om / steps_per_period
    dx = 1.0 / n_panels
    xv = (np.arange(n_panels) + 0.25) * dx
    xc = (np.arange(n_panels) + 0.75) * dx
    xs = 1.0 + (shed_offset_dx * dx if shed_offset_dx is not None else shed_offset_dt * dt)

    def kern(x, x0):  # vertical velocity at x of a unit clockwise vortex at x0
        return -1.0 / (2.0 * np.pi * (x - x0))

    a_inv = np.linalg.inv(kern(xc[:, None], xv[None, :]) - kern(xc[:, None], xs))
    wx = np.zeros(0)
    wg = np.zeros(0)
    mu1 = np.zeros(n_panels)
    mu2 = np.zeros(n_panels)
    n_max = int(wake_chords / dt)
    lift, times = [], []
    for n in range(1, steps_per_period * periods + 1):
        t = n * dt
        rhs = -(amp * np.sin(om * t) + amp * om * np.cos(om * t) * xc)
        rhs -= (kern(xc[:, None], wx[None, :]) - kern(xc[:, None], xs)) @ wg
        g = a_inv @ rhs
        edge = np.cumsum(g)
        mu = 0.5 * (edge + np.concatenate([[0.0], edge[:-1]]))
        lift.append(g.sum() + dx * np.sum((3 * mu - 4 * mu1 + mu2) / (2 * dt)))
        times.append(t)
        wx = np.append(wx + dt, xs + dt)[-n_max:]
        wg = np.append(wg, -g.sum() - wg.sum())[-n_max:]
        mu1, mu2 = mu, mu1
    lift = np.array(lift[-steps_per_period:])
    times = np.array(times[-steps_per_period:])
    return 2 * np.mean(lift * np.exp(-1j * om * times)) / (-1j * amp) / 0.5


def build_geometry(st, theta, q):
    """The lattice geometry point by point (dict of the ``Geometry`` arrays): body points
    (x, y, w(x)) and body normals (-w', 0, 1)/|.| rotated by R_y(theta), with every w and w' from
    its own interpolation rows."""
    rot = rotation_y(theta)
    q = np.asarray(q, dtype=float)

    def w_of(rows):
        return rows @ q if st.n_dof else np.zeros(rows.shape[0])

    w_vert, w_col, s_col = w_of(st.n_vert), w_of(st.n_col), w_of(st.dn_col)
    w_pan, w_ld, s_ld = w_of(st.n_panel), w_of(st.n_load), w_of(st.dn_load)
    z_body = rot @ np.array([0.0, 0.0, 1.0])
    verts = np.array([[rot @ [x, y, w_vert[i]] for y in st.y_vert] for i, x in enumerate(st.x_vert)])
    colloc, normals, load_pts, load_normals, areas, bn_q = [], [], [], [], [], []
    for i in range(st.nx):
        n_i = rot @ (np.array([-s_col[i], 0.0, 1.0]) / np.sqrt(1.0 + s_col[i] ** 2))
        l_i = rot @ (np.array([-s_ld[i], 0.0, 1.0]) / np.sqrt(1.0 + s_ld[i] ** 2))
        a_i = st.dy * np.hypot(st.x_panel[i + 1] - st.x_panel[i], w_pan[i + 1] - w_pan[i])
        for y in st.y_mid:
            colloc.append(rot @ [st.x_col[i], y, w_col[i]])
            load_pts.append(rot @ [st.x_load[i], y, w_ld[i]])
            normals.append(n_i)
            load_normals.append(l_i)
            areas.append(a_i)
            bn_q.append((z_body @ n_i) * st.n_col[i] if st.n_dof else np.zeros(0))
    colloc = np.array(colloc)
    normals = np.array(normals)
    r_cross = np.cross([0.0, 1.0, 0.0], colloc)
    return {
        "verts": verts, "colloc": colloc, "normals": normals, "areas": np.array(areas),
        "load_pts": np.array(load_pts), "load_normals": np.array(load_normals),
        "r_col_cross": r_cross, "bn_theta": np.einsum("kd,kd->k", r_cross, normals),
        "bn_q": np.array(bn_q).reshape(len(colloc), st.n_dof), "z_body": z_body,
    }  # fmt: skip


class NaiveFastSolver(FastCoupledSolver):
    """The fast fidelity step by step in Python: the twin of the numba interval kernel
    (:func:`piezotail_env.solvers.fast_kernel.run_interval`), written from the model's equations
    with the general :class:`~piezotail_env.structure.newmark.NewmarkIntegrator` (docs/fast.md).
    ``step`` returns a :class:`~piezotail_env.solvers.reference.StepRecord`."""

    def _wake_term(self) -> np.ndarray:
        """[A0^-1 W gamma_w ; V_z(legs) of the wake] (2K,) from the lumped groups (newest first)."""
        ops = self.ops
        cap = ops.capacity
        slots = (self.head[0] - np.arange(cap) + cap) % cap
        g = self.gw[slots]
        rel = np.arange(cap) - np.repeat(ops.group_centre, np.diff(ops.group_start))
        s0 = np.add.reduceat(g, ops.group_start[:-1], axis=0)
        s1 = np.add.reduceat(g * rel[:, None], ops.group_start[:-1], axis=0)
        return np.einsum("gj,gjr->r", s0, ops.wake_a) + np.einsum("gj,gjr->r", s1, ops.wake_b)

    def step(self, theta1: float, theta_dot1: float, theta_ddot1: float) -> StepRecord:
        """Advance to t + dt under the root pitch (theta, theta_t, theta_tt) at the new level."""
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        ops, beam = self.ops, self.beam
        k = ops.n_panels
        s0 = self.state
        self.step_index += 1
        ww = self._wake_term()
        c_n = theta1 * ops.g_theta + theta_dot1 * ops.g_thetad - ww[:k]
        if beam.n_dof:
            force = ops.p_gen @ c_n + ops.q_hist @ (-4.0 * self.g0 + self.g1)
            s1 = self.integrator.step(
                s0, theta_dot1, theta_ddot1, force=force, added_damping=self.c_a, added_stiffness=self.k_a
            )
            gam = c_n + ops.z_q @ s1.q + ops.z_v @ s1.v
        else:
            s1 = self.integrator.step(s0, theta_dot1, theta_ddot1)
            gam = c_n
        loads = self._loads(gam, ww[k:], theta1, theta_dot1, s1)
        torque = self.integrator.root_torque(s1, theta_dot1, theta_ddot1) - loads["moment"]
        # accept: history, shed
        self.g1, self.g0 = self.g0, gam
        cap = ops.capacity
        self.head[0] = (self.head[0] + 1) % cap
        self.gw[self.head[0]] = gam[(ops.nx - 1) * ops.ny :]
        self.last_circulation = gam
        self.state = s1
        return StepRecord(
            state=s1,
            root_torque_n_m=float(torque),
            thrust_n=loads["thrust"],
            lateral_force_n=loads["lateral"],
            input_power_w=loads["p_in"],
            fluid_power_w=loads["p_fluid"],
            propulsive_power_w=loads["thrust"] * ops.speed,
            newton_iterations=1,
        )

    def _loads(self, gam, vz_wake, theta, theta_dot, s1) -> dict:
        ops = self.ops
        ny, rho = ops.ny, ops.rho
        n = ops.n_dof
        qd = s1.v if n else np.zeros(0)
        q = s1.q if n else np.zeros(0)
        v_leg = np.repeat(-ops.x_span * theta_dot + ops.n_span @ qd, ny)
        v_ld = np.repeat(-ops.x_load * theta_dot + ops.n_load @ qd, ny)
        slope_ld = np.repeat(-theta + ops.dn_load @ q, ny)
        gnet = ops.net @ gam
        vz = ops.vb @ gam + vz_wake - v_leg
        l_y = np.tile(ops.span_len, ops.nx)
        fz_leg = rho * ops.speed * gnet * l_y
        fz_uns = ops.fz_uns @ (3.0 * gam - 4.0 * self.g0 + self.g1)
        fx = -np.sum(rho * gnet * l_y * vz) - np.sum(fz_uns * slope_ld)
        x_leg = np.repeat(ops.x_span, ny)
        x_ld = np.repeat(ops.x_load, ny)
        my = -float(x_leg @ fz_leg + x_ld @ fz_uns)
        return {
            "thrust": float(-fx),
            "lateral": float(fz_leg.sum() + fz_uns.sum()),
            "moment": my,
            "p_in": -my * theta_dot,
            "p_fluid": -float(fz_leg @ v_leg + fz_uns @ v_ld),
        }
