"""A prescribed motion shared by the UVLM tests: the tail pitching and bending together."""

from __future__ import annotations

import math

import numpy as np


def pitch_and_bend(solver, n_steps: int = 40) -> list:
    """Step ``solver`` (a UVLMSolver) through ``n_steps`` of theta = 0.14 sin(40 t) rad with the
    generalized coordinates 2e-3 sin(40 t) along a linear shape; the UVLMResult of each step."""
    shape = np.linspace(0.0, 1.0, solver.n_dof)
    out = []
    for n in range(1, n_steps + 1):
        t = n * solver.dt
        q, q_dot = 2e-3 * math.sin(40.0 * t) * shape, 0.08 * math.cos(40.0 * t) * shape
        out.append(solver.step(0.14 * math.sin(40.0 * t), 5.6 * math.cos(40.0 * t), q, q_dot))
    return out
