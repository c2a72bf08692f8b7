"""Diagnostic for docs/fast.md ("What is left"): how much of the fast model's 8-degree gap each
geometric nonlinearity of the wake closes (run by hand, ~30 s per case per variant, not a test).

    python benchmarks/fast_wake_geometry.py uni 6 2e4      # tail (uni|bare), k, R (Ohm)

The fast model's Python step (``NaiveFastSolver`` of ``tests/naive.py``) is run with its wake term
replaced by exact Biot-Savart over the wake rows at their shed lateral positions Z_m (the trailing
edge's Z when the row was shed), evaluated relative to the plate at the Newmark predictor.
Variants: "displaced" (z normals), "+normals" (exact collocation normals), "+x" (rows' x at the
rotated trailing edge, as the reference sheds them). Compare with the reference's values in
docs/fast.md ("Agreement at 8 deg").
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

import piezotail_env as pt
from piezotail_env.fluid.uvlm import UVLMSolver
from piezotail_env.fluid.uvlm.kernels import influence_matrix
from piezotail_env.kinematics import HarmonicPitch

# the fast model's Python step (NaiveFastSolver.step, the numba kernel's twin) lives with the tests,
# not in the package: its wake term (_wake_term) is the hook this diagnostic replaces
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from naive import NaiveFastSolver  # noqa: E402


class DisplacedWakeSolver(NaiveFastSolver):
    """The fast model with a geometrically exact (displaced) wake term; slow (Python + BS)."""

    exact_normals = False
    shift_x = False

    def reset(self, theta_ddot0=0.0):
        out = super().reset(theta_ddot0)  # a Trajectory (one row)
        self.z_lines = np.zeros(self.ops.capacity)
        self.core2 = UVLMSolver(self.config, self.dt).core_radius_squared
        return out

    def _plate(self, theta, q, x, nrow, dnrow=None):
        nd = self.beam.n_dof
        w = nrow @ q if nd else np.zeros(len(x))
        c, s = math.cos(theta), math.sin(theta)
        pos_x, pos_z = x * c - w * s, x * s + w * c
        if dnrow is None:
            return pos_x, pos_z, None
        wp = dnrow @ q if nd else np.zeros(len(x))
        nb = np.stack([-wp, np.ones_like(wp)], 1) / np.sqrt(1.0 + wp**2)[:, None]
        return pos_x, pos_z, (c * nb[:, 0] + s * nb[:, 1], -s * nb[:, 0] + c * nb[:, 1])

    def _wake_term(self):
        ops, st = self.ops, self.ops.stations
        cap, ny, nx, k = ops.capacity, ops.ny, ops.nx, ops.n_panels
        s, dt = self.state, self.dt
        qp = s.q + dt * s.v + 0.5 * dt * dt * s.a if self.beam.n_dof else np.zeros(0)
        th = self._theta_new
        slots = (self.head[0] - np.arange(cap) + cap) % cap
        xte, zte, _ = self._plate(th, qp, st.x_vert[nx : nx + 1], st.n_vert[nx : nx + 1])
        wv = np.zeros((cap + 1, ny + 1, 3))
        x0 = xte[0] if self.shift_x else st.x_vert[nx]
        wv[:, :, 0] = (x0 + ops.speed * dt * np.arange(cap + 1))[:, None]
        wv[:, :, 1] = st.y_vert[None, :]
        wv[:, :, 2] = np.concatenate([zte, self.z_lines[slots]])[:, None]
        gw = self.gw[slots].ravel()
        y_mid = 0.5 * (st.y_vert[:-1] + st.y_vert[1:])

        def points(x, nrow, dnrow, exact_n):
            px, pz, nrm = self._plate(th, qp, x, nrow, dnrow)
            pts = np.zeros((len(x) * ny, 3))
            pts[:, 0], pts[:, 1], pts[:, 2] = np.repeat(px, ny), np.tile(y_mid, len(x)), np.repeat(pz, ny)
            nor = np.zeros_like(pts)
            nor[:, 2] = 1.0
            if exact_n:
                nor[:, 0], nor[:, 2] = np.repeat(nrm[0], ny), np.repeat(nrm[1], ny)
            return pts, nor

        out = []
        for pts, nor in (points(st.x_col, st.n_col, st.dn_col, self.exact_normals),
                         points(st.x_vert[:nx], st.n_vert[:nx], st.n_vert[:nx], False)):  # fmt: skip
            m = np.zeros((k, cap * ny))
            influence_matrix(wv, pts, nor, self.core2, m)
            out.append(m @ gw)
        return np.concatenate([ops.ainv @ out[0], out[1]])

    def step(self, theta1, theta_dot1, theta_ddot1):
        self._theta_new = theta1
        rec = super().step(theta1, theta_dot1, theta_ddot1)
        st, nx = self.ops.stations, self.ops.nx
        q = self.state.q if self.beam.n_dof else np.zeros(0)
        _, z_te, _ = self._plate(theta1, q, st.x_vert[nx : nx + 1], st.n_vert[nx : nx + 1])
        self.z_lines[self.head[0]] = z_te[0]
        return rec


def run(cls, piezo: bool, k: float, r: float, cycles: int = 8, amp_deg: float = 8.0) -> dict:
    """Same kinematics and averaging as bench_fast.py compare (2-cycle ramp, last 2 cycles)."""
    cfg = pt.TailConfig(piezo=piezo)
    f = cfg.frequency_hz(k)
    dt = pt.default_time_step(cfg, f)
    n = int(math.ceil(cycles / f / dt - 1e-9))
    motion = HarmonicPitch(math.radians(amp_deg), f, ramp_time_s=2.0 / f)
    th, thd, thdd = motion.evaluate(np.arange(n + 1) * dt)
    s = cls(cfg, r, dt, wake_lumping=0.0)
    s.reset(thdd[0])
    hist = np.array([[rec.state.voltage, rec.thrust_n, rec.input_power_w]
                     for rec in (s.step(th[i], thd[i], thdd[i]) for i in range(1, n + 1))])  # fmt: skip
    last = hist[-int(round(2 / f / dt)) :]
    return {"voltage_amplitude_v": 0.5 * np.ptp(last[:, 0]), "thrust_n": last[:, 1].mean(),
            "input_power_w": last[:, 2].mean()}  # fmt: skip


def main() -> None:
    piezo, k, r = sys.argv[1] == "uni", float(sys.argv[2]), float(sys.argv[3])
    print("planar (the fast model)", run(NaiveFastSolver, piezo, k, r))
    for name, normals, shift in (("displaced", False, False), ("+normals", True, False), ("+x", True, True)):
        cls = type(name, (DisplacedWakeSolver,), {"exact_normals": normals, "shift_x": shift})
        print(name, run(cls, piezo, k, r), flush=True)


if __name__ == "__main__":
    main()
