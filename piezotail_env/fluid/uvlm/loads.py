"""Loads of the UVLM: Kutta-Joukowski on every ring leg plus the unsteady term, totals, powers
and the consistent projection onto the beam DOFs.

Force on the plate (see ``docs/uvlm.md`` for the derivation and sign conventions):

* every unique bound leg (segment A -> B with its net circulation) gets
  ``F = rho Gamma_net (V x (B - A))`` with V the total local fluid velocity relative to the leg at
  its midpoint (free stream - body motion + induced). The trailing legs of the last ring row carry
  the vorticity shed during the last step (Gamma_TE - Gamma_wake1); by default they get no force
  (it lies in the force-free wake; ``UVLMSolver(te_leg_force=True)`` includes it);
* every panel gets ``rho A dGamma/dt n`` at its collocation point (n the unit normal, A the panel
  area, dGamma/dt of its ring).

The generalized force is ``sum N(x)^T (F . z_B)`` over the load points (leg midpoints and
collocation points), with the rigid extension of N behind the trailing edge: the same virtual-work
projection the lattice geometry uses, so power and generalized force are consistent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from piezotail_env.fluid.uvlm.kernels import leg_forces
from piezotail_env.fluid.uvlm.lattice import Geometry, Stations

__all__ = ["UVLMResult", "compute_loads", "segment_body_velocity"]


@dataclass(frozen=True)
class UVLMResult:
    """Loads of one UVLM solve (SI units, inertial frame I unless stated).

    :ivar force_n: (3,) total fluid force on the tail (N).
    :ivar moment_root_n_m: (3,) fluid moment about the root / leading edge (N m).
    :ivar thrust_n: -F_X, positive = propulsion (N).
    :ivar lateral_force_n: F_Z (N).
    :ivar input_power_w: -M_root . Omega, power the root actuator gives the fluid (W), eq. 32.
    :ivar fluid_power_w: -sum F_k . v_k, total power from the body to the fluid (W).
    :ivar propulsive_power_w: thrust * U_inf (W), eq. 33.
    :ivar panel_forces_n: (Nx, Ny, 3) force per panel (N).
    :ivar generalized_force: (n_dof,) projection onto the beam DOFs q (N, N m).
    :ivar bound_circulation: (Nx, Ny) ring circulations (m^2/s).
    :ivar circulation_rate: (Nx, Ny) dGamma/dt used in the unsteady term (m^2/s^2).
    :ivar unsteady_force_n: (3,) the rho A dGamma/dt n part of ``force_n`` (N).
    :ivar unsteady_moment_n_m: (3,) its part of ``moment_root_n_m`` (N m).
    """

    force_n: np.ndarray
    moment_root_n_m: np.ndarray
    thrust_n: float
    lateral_force_n: float
    input_power_w: float
    fluid_power_w: float
    propulsive_power_w: float
    panel_forces_n: np.ndarray
    generalized_force: np.ndarray
    bound_circulation: np.ndarray
    circulation_rate: np.ndarray
    unsteady_force_n: np.ndarray
    unsteady_moment_n_m: np.ndarray

    def coefficients(self, rho: float, speed: float, span: float, chord: float) -> dict:
        """Instantaneous C_T, C_L (= C_Z), C_P and C_fluid_P of eq. 34 (q_inf b c reference)."""
        qa = 0.5 * rho * speed**2 * span * chord
        return {
            "C_T": self.thrust_n / qa,
            "C_L": self.lateral_force_n / qa,
            "C_P": self.input_power_w / (qa * speed),
            "C_P_fluid": self.fluid_power_w / (qa * speed),
        }


def segment_body_velocity(st: Stations, v_vert: np.ndarray) -> np.ndarray:
    """Body velocity at the bound segments' midpoints, (S_b, 3), in ``lattice_segments`` order.

    The average of the two end vertices' velocities (each leg moves as the straight chord between
    its ends)."""
    span = 0.5 * (v_vert[:, :-1] + v_vert[:, 1:])
    stream = 0.5 * (v_vert[:-1] + v_vert[1:])
    return np.concatenate([span.reshape(-1, 3), stream.reshape(-1, 3)], axis=0)


def _moment_sum(r: np.ndarray, f: np.ndarray) -> np.ndarray:
    """sum_i r_i x f_i for (n, 3) arrays, from the antisymmetric part of r^T f (one 3 x 3 product;
    np.cross over the rows costs several times more for the lattice's few hundred legs)."""
    m = r.T @ f
    return np.array([m[1, 2] - m[2, 1], m[2, 0] - m[0, 2], m[0, 1] - m[1, 0]])


def compute_loads(
    st: Stations,
    geom: Geometry,
    seg_net: np.ndarray,
    vel_rel: np.ndarray,
    v_body_mid: np.ndarray,
    v_body_col: np.ndarray,
    gamma: np.ndarray,
    gamma_dot: np.ndarray,
    doublet_rate: np.ndarray,
    theta_dot: float,
    rho: float,
    speed: float,
) -> UVLMResult:
    """Assemble :class:`UVLMResult`.

    :param seg_net: (7, S_b) bound segments with the *net* circulation (trailing-edge legs include
        minus the newest wake ring).
    :param vel_rel: (S_b, 3) total fluid velocity relative to each leg at its midpoint (m/s).
    :param v_body_mid: (S_b, 3), :param v_body_col: (K, 3) body velocities (m/s).
    :param gamma: (K,) ring circulations; :param gamma_dot: (K,) their time derivative.
    :param doublet_rate: (K,) rate of the doublet strength at the load points (= gamma_dot for
        the classic form, the mean of the rates of the rings either side of the panel centre for
        the panel-centre form).
    :param v_body_col: (K, 3) body velocity at the unsteady-term load points.
    """
    nx, ny = st.nx, st.ny
    f_leg = np.empty((seg_net.shape[1], 3))
    leg_forces(seg_net, vel_rel, rho, f_leg)
    f_uns = (rho * geom.areas * doublet_rate)[:, None] * geom.load_normals
    mids = 0.5 * (seg_net[0:3] + seg_net[3:6]).T
    force = f_leg.sum(axis=0) + f_uns.sum(axis=0)
    m_uns = _moment_sum(geom.load_pts, f_uns)
    moment = _moment_sum(mids, f_leg) + m_uns
    fluid_power = -(np.einsum("sd,sd->", f_leg, v_body_mid) + np.einsum("kd,kd->", f_uns, v_body_col))
    input_power = -moment[1] * theta_dot
    thrust = -force[0]

    n_span = (nx + 1) * ny
    fs = f_leg[:n_span].reshape(nx + 1, ny, 3)
    ft = f_leg[n_span:].reshape(nx, ny + 1, 3)
    panel = f_uns.reshape(nx, ny, 3).copy()
    panel += fs[:nx]
    panel[nx - 1] += fs[nx]
    panel += 0.5 * (ft[:, :-1] + ft[:, 1:])
    panel[:, 0] += 0.5 * ft[:, 0]
    panel[:, -1] += 0.5 * ft[:, -1]

    if st.n_dof:
        zb = geom.z_body
        fz_span = (fs @ zb).sum(axis=1)
        fz_stream = (ft @ zb).sum(axis=1)
        fz_uns = (f_uns.reshape(nx, ny, 3) @ zb).sum(axis=1)
        gen = (
            st.n_vert.T @ fz_span
            + (0.5 * (st.n_vert[:-1] + st.n_vert[1:])).T @ fz_stream
            + st.n_load.T @ fz_uns
        )
    else:
        gen = np.zeros(0)
    return UVLMResult(
        force_n=force,
        moment_root_n_m=moment,
        thrust_n=float(thrust),
        lateral_force_n=float(force[2]),
        input_power_w=float(input_power),
        fluid_power_w=float(fluid_power),
        propulsive_power_w=float(thrust * speed),
        panel_forces_n=panel,
        generalized_force=gen,
        bound_circulation=gamma.reshape(nx, ny).copy(),
        circulation_rate=gamma_dot.reshape(nx, ny).copy(),
        unsteady_force_n=f_uns.sum(axis=0),
        unsteady_moment_n_m=m_uns,
    )
