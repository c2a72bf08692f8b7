"""Frames of ``PiezoTail-v0`` (``render_mode="rgb_array"``, ``"rgb_array_list"``, ``"human"``): a side
view of the deformed tail and its wake (every fidelity: the free or prescribed sheet of the
nonlinear ones, the frozen planar sheet of the linear model), coloured by the circulation of the
mid-span wake rings, with the command, the thrust and the harvested power. Imported lazily by the
environment, so headless training never loads matplotlib."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["render_frame", "HumanWindow"]


def _tail_line(env) -> tuple[np.ndarray, np.ndarray]:
    """Inertial (X, Z) of the tail's chord line, from the beam state (m)."""
    from piezotail_env.structure.beam import interpolation_matrices

    cfg = env.config
    x = np.linspace(0.0, cfg.chord_m, 41)
    solver = env.solver
    q = solver.state.q if solver is not None and solver.state is not None else np.zeros(0)
    w = interpolation_matrices(x, cfg.chord_m, cfg.n_elements)[0] @ q if q.size else np.zeros_like(x)
    th = env.root_pitch()[0]
    return x * math.cos(th) + w * math.sin(th), -x * math.sin(th) + w * math.cos(th)


def render_frame(env, width: int = 640, height: int = 360) -> np.ndarray:
    """An RGB frame (height, width, 3) uint8 of the environment's current state."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cfg = env.config
    c = cfg.chord_m
    fig = Figure(figsize=(width / 100, height / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes([0.06, 0.12, 0.92, 0.72])
    solver = env.solver
    snapshot = solver.wake_snapshot() if solver is not None else None
    x_right = 2.0
    if snapshot is not None and snapshot[0].shape[0]:
        gam, verts = snapshot
        j = verts.shape[1] // 2
        xs = 0.5 * (verts[1:, j, 0] + verts[:-1, j, 0])
        zs = 0.5 * (verts[1:, j, 2] + verts[:-1, j, 2])
        g = gam[:, min(j, gam.shape[1] - 1)]
        lim = max(float(np.max(np.abs(g))), 1e-12)
        ax.scatter(xs / c, zs / c, c=g, cmap="coolwarm", vmin=-lim, vmax=lim, s=6)
        x_right = max(x_right, float(np.max(xs)) / c + 0.3)
        fig.text(0.98, 0.95, "wake: mid-span ring circulation (red > 0, blue < 0)", fontsize=8, ha="right")
    xt, zt = _tail_line(env)
    ax.plot(xt / c, zt / c, color="k", lw=3)
    ax.plot([0], [0], "o", color="tab:red")
    ax.set_xlim(-0.3, x_right)
    ax.set_ylim(-0.8, 0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("X / c (downstream)")
    ax.set_ylabel("Z / c")
    amp, f, r = env.command
    info = env.last_statistics or {}
    fig.text(0.06, 0.9, f"theta0 = {amp:.1f} deg   f = {f:.2f} Hz   R = {r:.3g} Ohm   t = {env.time_s:.2f} s",
             fontsize=10)  # fmt: skip
    if info:
        fig.text(0.06, 0.85, f"thrust = {info.get('thrust_n', 0.0) * 1e3:.1f} mN   "
                 f"harvested = {info.get('harvested_power_w', 0.0) * 1e3:.3f} mW", fontsize=10)  # fmt: skip
    canvas.draw()
    buf = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    return buf


class HumanWindow:
    """A matplotlib window that shows frames (``render_mode="human"``)."""

    def __init__(self) -> None:
        import matplotlib.pyplot as plt

        self._plt = plt
        self.fig, self.ax = plt.subplots()
        self.ax.axis("off")
        self.im = None

    def show(self, frame: np.ndarray) -> None:
        if self.im is None:
            self.im = self.ax.imshow(frame)
        else:
            self.im.set_data(frame)
        self._plt.pause(0.001)

    def close(self) -> None:
        self._plt.close(self.fig)
