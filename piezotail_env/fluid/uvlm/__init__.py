"""3D unsteady vortex-lattice method (UVLM) for the pitching, deflecting tail (paper section 2.2).

Public API::

    from piezotail_env.fluid.uvlm import UVLMSolver
    s = UVLMSolver(cfg, dt, wake="prescribed", wake_length_chords=6.0, core_radius=1e-3)
    s.reset()
    res = s.solve(theta, theta_dot, q, q_dot)   # loads at the new level, no state change
    s.advance()                                 # shed (Kutta), convect the wake, store Gamma

Conventions and algorithm: ``docs/uvlm.md``; validation: ``docs/validation.md``; speed:
``docs/performance.md``.
"""

from piezotail_env.fluid.uvlm.loads import UVLMResult
from piezotail_env.fluid.uvlm.solver import (
    DEFAULT_CORE_RADIUS_CHORDS,
    DEFAULT_SHED_OFFSET,
    DEFAULT_WAKE_LENGTH_CHORDS,
    UVLMSolver,
)

__all__ = [
    "UVLMSolver",
    "UVLMResult",
    "DEFAULT_CORE_RADIUS_CHORDS",
    "DEFAULT_SHED_OFFSET",
    "DEFAULT_WAKE_LENGTH_CHORDS",
]
