"""Analytic fluid Jacobian dF/dq_t of the UVLM generalized force (for the strongly coupled step).

At fixed geometry (theta, q) and a frozen wake, the UVLM is linear in the structural velocities:
the no-penetration right-hand side is ``b0 + B_q q_t`` (:meth:`UVLMSolver.body_rhs_matrix`), so the
ring circulations are ``Gamma = A^-1 (b0 + B_q q_t)`` and

* the unsteady term ``rho A dGamma/dt n`` is linear in Gamma (BDF2: dGamma/dt = 3 Gamma / (2 dt) +
  history), which is the *added mass* of the fluid: with q_t^{n+1} = v_hat + dt/2 q_tt^{n+1}
  (Newmark) it contributes ~ rho A^-1-shaped mass 3/4 rho A G to the structural mass;
* each Kutta-Joukowski leg force ``rho Gamma_net (V x l)`` is bilinear in (Gamma, V), with V affine
  in Gamma (bound induction W Gamma) and in q_t (minus the body velocity), which gives the *added
  damping*.

So dF/dq_t is exact and cheap: ``G = A^-1 B_q`` (K x n), the bound-leg induction matrix W
(S x 3 x K, built once per geometry), and a few products. The dependence of the loads on the
geometry q (a geometric stiffness) is left out: it is small for the small deflections of the beam,
so the Newton iteration that uses this Jacobian is a quasi-Newton iteration (converging linearly
with a small rate; see docs/model.md).
"""

from __future__ import annotations

import numpy as np

from piezotail_env.fluid.uvlm.kernels import lattice_segment_count, lattice_segments, ring_induction_matrix
from piezotail_env.fluid.uvlm.solver import UVLMSolver

__all__ = ["FluidJacobian"]


class FluidJacobian:
    """Builds J = dF_gen/dq_t (n_dof x n_dof) at the geometry of a solver's last :meth:`solve`.

    :param solver: the :class:`UVLMSolver` whose generalized force is differentiated.
    """

    def __init__(self, solver: UVLMSolver) -> None:
        st = solver.stations
        self.solver = solver
        nx, ny = st.nx, st.ny
        self.n_seg = lattice_segment_count(nx, ny)
        k = nx * ny
        # incidence of rings on unique segments (with signs), from the lattice kernel itself
        d = np.zeros((self.n_seg, k))
        seg = np.empty((7, self.n_seg))
        verts = np.zeros((nx + 1, ny + 1, 3))
        for r in range(k):
            g = np.zeros((nx, ny))
            g.flat[r] = 1.0
            lattice_segments(verts, g, seg)
            d[:, r] = seg[6]
        self.incidence = d
        self._ring_seg = np.array([np.flatnonzero(d[:, r]) for r in range(k)], dtype=np.int64)  # (K, 4)
        self._ring_sign = np.ascontiguousarray(np.take_along_axis(d.T, self._ring_seg, axis=1))
        # interpolation rows at the legs' midpoints and the collocation points (as in loads.py)
        if st.n_dof:
            n_span = np.repeat(st.n_vert, ny, axis=0)
            n_stream = np.repeat(0.5 * (st.n_vert[:-1] + st.n_vert[1:]), ny + 1, axis=0)
            self.n_mid = np.concatenate([n_span, n_stream], axis=0)
            self.n_load = np.repeat(st.n_load, ny, axis=0)
        else:
            self.n_mid = np.zeros((self.n_seg, 0))
            self.n_load = np.zeros((k, 0))
        self._w = np.zeros((self.n_seg, 3, k))
        self._w_key: bytes | None = None

    def induction(self, seg: np.ndarray) -> np.ndarray:
        """W (S, 3, K): velocity at each bound leg's midpoint per unit circulation of each ring
        (one numba kernel: each unique segment evaluated once per midpoint)."""
        key = seg[:6].tobytes()
        if key == self._w_key:
            return self._w
        mids = np.ascontiguousarray(0.5 * (seg[0:3] + seg[3:6]).T)
        ring_induction_matrix(mids, np.ascontiguousarray(seg), self._ring_seg, self._ring_sign,
                              self.solver.core_radius_squared, self._w)  # fmt: skip
        self._w_key = key
        return self._w

    def unsteady_matrix(self, g: np.ndarray | None = None) -> np.ndarray:
        """The unsteady (added-mass) part of dF_gen/dq_t at the solver's last solve, (n, n): the
        term rho A (n . z_B) mu_t at the load points, with mu_t (the doublet rate) linear in
        dGamma/dt, affine in Gamma (BDF2 / Euler), and Gamma = A^-1 B_q q_t; differentiated through
        the solver's own operators. Cheap (no Biot-Savart). ``g`` = A^-1 B_q if known."""
        sv = self.solver
        if sv.last_solve is None:
            raise RuntimeError("FluidJacobian needs a solver.solve() first")
        geom = sv.last_solve[0]
        n = sv.n_dof
        if n == 0:
            return np.zeros((0, 0))
        if g is None:
            g = sv.circulation(geom.bn_q)
        zero = np.zeros(sv.n_panels)
        dgdot = sv.circulation_rate_of(g.T) - sv.circulation_rate_of(zero)  # (n, K)
        dmu = sv.doublet_rate(dgdot).T  # (K, n), linear
        nz = geom.load_normals @ geom.z_body
        return self.n_load.T @ ((sv.rho * geom.areas * nz)[:, None] * dmu)

    def matrix(self) -> np.ndarray:
        """dF_gen/dq_t at the solver's last solve (N s/m blocks), shape (n_dof, n_dof)."""
        sv = self.solver
        if sv.last_solve is None:
            raise RuntimeError("FluidJacobian.matrix() needs a solver.solve() first")
        geom, gamma, seg, theta_dot, q_dot = sv.last_solve
        n = sv.n_dof
        if n == 0:
            return np.zeros((0, 0))
        st = sv.stations
        rho = sv.rho
        w = self.induction(seg)
        g = sv.circulation(geom.bn_q)  # G = A^-1 B_q, (K, n)
        zb = geom.z_body
        j_uns = self.unsteady_matrix(g)
        # Kutta-Joukowski legs: f = rho Gamma_net (V x l)
        a_pts = seg[0:3].T
        lvec = (seg[3:6] - seg[0:3]).T
        gnet = seg[6].copy()
        te0 = st.nx * st.ny
        dgam = self.incidence @ g  # (S, n)
        if sv.te_leg_force:
            gnet[te0 : te0 + st.ny] += sv.wake.first_row_gamma()
        else:
            gnet[te0 : te0 + st.ny] = 0.0
            dgam[te0 : te0 + st.ny] = 0.0
        v_wake_mid = sv.wake_velocity(geom)[1]
        mids = a_pts + 0.5 * lvec
        v_body = theta_dot * np.stack([mids[:, 2], np.zeros(len(mids)), -mids[:, 0]], axis=1)
        v_body += (self.n_mid @ q_dot)[:, None] * zb[None, :]
        vel = v_wake_mid + np.einsum("sdk,k->sd", w, gamma) - v_body
        vel[:, 0] += sv.speed
        dvel = np.einsum("sdk,kn->sdn", w, g) - zb[None, :, None] * self.n_mid[:, None, :]
        # z_B . (V x l) = V . (l x z_B) and z_B . (dV x l) = dV . (l x z_B)
        lxz = np.empty_like(lvec)
        lxz[:, 0] = lvec[:, 1] * zb[2] - lvec[:, 2] * zb[1]
        lxz[:, 1] = lvec[:, 2] * zb[0] - lvec[:, 0] * zb[2]
        lxz[:, 2] = lvec[:, 0] * zb[1] - lvec[:, 1] * zb[0]
        vxl_z = np.einsum("sd,sd->s", vel, lxz)
        dfz = rho * (dgam * vxl_z[:, None] + gnet[:, None] * np.einsum("sdn,sd->sn", dvel, lxz))
        j_kj = self.n_mid.T @ dfz
        return j_kj + j_uns
