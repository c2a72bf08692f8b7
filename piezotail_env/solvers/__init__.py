"""Coupled solvers, one per fidelity, behind one protocol (:mod:`.base`) and one registry
(:mod:`.registry`): ``make_solver(fidelity, config, dt, load_resistance_ohm, **options)``.

* ``reference`` (:mod:`.reference`): the nonlinear UVLM, strongly coupled;
* ``medium`` (:mod:`.medium`): the reference with cheaper numerical settings;
* ``fast`` (:mod:`.fast`): the linearised lattice, one numba call per control interval.
"""

from piezotail_env.solvers.base import ConvergenceError, DivergenceError, Solver, SolverError, Trajectory
from piezotail_env.solvers.registry import FIDELITIES, FLUID_MODELS, WAKE_MODELS, make_solver

__all__ = [
    "FIDELITIES",
    "FLUID_MODELS",
    "WAKE_MODELS",
    "ConvergenceError",
    "DivergenceError",
    "Solver",
    "SolverError",
    "Trajectory",
    "make_solver",
]
