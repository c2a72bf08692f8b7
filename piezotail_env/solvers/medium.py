"""The ``medium`` fidelity: the reference UVLM, geometrically nonlinear, made cheaper.

Same lattice, displaced prescribed wake, loads, Newmark/circuit recursion and strongly coupled
Newton step as the reference (``fidelity="reference"``:
:class:`~piezotail_env.solvers.reference.CoupledSolver` with ``fluid="uvlm"``), with three numerical
settings changed, each with its convergence study in ``docs/medium.md``:

* **far-wake coarsening** (``far_wake_coarsening``, default :data:`DEFAULT_FAR_WAKE_COARSENING`):
  for the induced velocity on the body the wake's rings are amalgamated into geometric groups
  (error ~ coarsening^2: about 1 % on thrust and 0.5 % on voltage at the default, at 8-12 deg),
  so the cost of a solve no longer grows with the wake length;
* **Newton tolerance** :data:`MEDIUM_NEWTON_TOLERANCE` instead of the configuration's (1e-8 by
  default): ~2.6-3.7 solves per step instead of 4-5, with < 0.05 % change;
* **lagged fluid Jacobian**: rebuilt every :data:`MEDIUM_JACOBIAN_INTERVAL` steps instead of every
  step (the Newton loop still converges to its tolerance; < 0.01 % change).

Unlike the ``fast`` fidelity it keeps every geometric nonlinearity (the deflected, rotated lattice,
exact normals, the wake at its shed positions), so it follows the reference at the large amplitudes
where the linearised model overstates the in-water resonance. It is 2.5-7x cheaper than the
reference at the default 3-chord wake (more with longer wakes or finer time steps) and ~150x dearer
than the fast model (docs/performance.md).
"""

from __future__ import annotations

from piezotail_env.config import TailConfig
from piezotail_env.solvers.reference import CoupledSolver

__all__ = [
    "DEFAULT_FAR_WAKE_COARSENING",
    "MEDIUM_JACOBIAN_INTERVAL",
    "MEDIUM_NEWTON_TOLERANCE",
    "medium_solver",
]

#: Far-wake coarsening of the medium fidelity (docs/medium.md: ~1 % on thrust at k = 6, 8 deg).
DEFAULT_FAR_WAKE_COARSENING = 0.1
#: Newton tolerance of the medium fidelity (eq. 51; docs/medium.md: < 0.05 % change from 1e-8).
MEDIUM_NEWTON_TOLERANCE = 1e-5
#: Steps between rebuilds of the fluid Jacobian (docs/medium.md: < 0.01 % change at 1-16).
MEDIUM_JACOBIAN_INTERVAL = 8


def medium_solver(
    config: TailConfig,
    load_resistance_ohm: float,
    dt: float,
    far_wake_coarsening: float = DEFAULT_FAR_WAKE_COARSENING,
    uvlm_options: dict | None = None,
    min_flow_speed: float | None = None,
) -> CoupledSolver:
    """A :class:`CoupledSolver` of the medium fidelity (prescribed wake, coarsened far wake, Newton
    to :data:`MEDIUM_NEWTON_TOLERANCE` or the config's, whichever is looser, Jacobian rebuilt every
    :data:`MEDIUM_JACOBIAN_INTERVAL` steps). ``uvlm_options`` are
    further :class:`~piezotail_env.fluid.uvlm.UVLMSolver` keywords (``wake_length_chords``, ...);
    ``min_flow_speed`` sizes the wake for :meth:`CoupledSolver.set_flow_speed`."""
    if not isinstance(config, TailConfig):
        raise ValueError(f"config must be a TailConfig, got {type(config).__name__}")
    opts = {"far_wake_coarsening": far_wake_coarsening}
    opts.update(uvlm_options or {})
    cfg = config.replace(newton_tolerance=max(config.newton_tolerance, MEDIUM_NEWTON_TOLERANCE))
    solver = CoupledSolver(
        cfg,
        load_resistance_ohm,
        dt,
        fluid="uvlm",
        wake="prescribed",
        uvlm_options=opts,
        min_flow_speed=min_flow_speed,
    )
    solver.jacobian_interval = MEDIUM_JACOBIAN_INTERVAL
    # the medium fidelity's Newton loop as measured in docs/medium.md: the constant-acceleration
    # predictor and a far-wake refresh at every step (at its looser tolerance the reference's
    # cheaper first iterate moves its results by ~1e-3, within the tolerance, not measured there)
    solver.predictor = "constant_acceleration"
    solver.accept_predictor_wake = False
    return solver
