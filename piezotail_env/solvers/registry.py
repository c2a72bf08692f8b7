"""The one registry of solver fidelities: ``FIDELITIES`` and ``make_solver``.

Every driver (``simulate``, the environment, sweeps, the CLI) makes its solver here and never
branches on the fidelity's name. Adding a fidelity is one module implementing
:class:`~piezotail_env.solvers.base.Solver` plus one :func:`register` call below
(docs/architecture.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from piezotail_env.config import TailConfig
from piezotail_env.solvers.accurate import AccurateSolver
from piezotail_env.solvers.base import Solver
from piezotail_env.solvers.fast import FastCoupledSolver
from piezotail_env.solvers.medium import medium_solver
from piezotail_env.solvers.reference import FLUID_MODELS, WAKE_MODELS, CoupledSolver

__all__ = [
    "FIDELITIES",
    "FLUID_MODELS",
    "WAKE_MODELS",
    "Fidelity",
    "fidelity_info",
    "make_solver",
    "register",
]


@dataclass(frozen=True)
class Fidelity:
    """A registered fidelity.

    :ivar name: its name (``fidelity=...``).
    :ivar summary: one line for ``--help`` texts and docs.
    :ivar build: ``build(config, dt, load_resistance_ohm, fluid=, wake=, **options) -> Solver``.
    :ivar fluids: the ``fluid`` models it supports. :ivar wakes: the ``wake`` models it supports.
    :ivar variable_time_step: its solvers have ``set_time_step(dt)`` and take ``min_time_step=``
        (so a driver may give every flapping cycle the same number of steps).
    :ivar variable_flow_speed: its solvers have ``set_flow_speed(U)`` and take ``min_flow_speed=``
        (a swimming speed that changes between control intervals, prescribed wake).
    """

    name: str
    summary: str
    build: Callable[..., Solver]
    fluids: tuple[str, ...]
    wakes: tuple[str, ...]
    variable_time_step: bool = False
    variable_flow_speed: bool = False


_REGISTRY: dict[str, Fidelity] = {}


def register(fidelity: Fidelity) -> None:
    """Add a fidelity to the registry (its name must be new)."""
    if fidelity.name in _REGISTRY:
        raise ValueError(f"fidelity {fidelity.name!r} is already registered")
    _REGISTRY[fidelity.name] = fidelity


def fidelity_info(name: str) -> Fidelity:
    """The registered :class:`Fidelity` called ``name`` (``ValueError`` naming the choices)."""
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"fidelity must be one of {tuple(_REGISTRY)}, got {name!r}") from None


def make_solver(
    fidelity: str,
    config: TailConfig,
    dt: float,
    load_resistance_ohm: float,
    *,
    fluid: str = "uvlm",
    wake: str = "prescribed",
    **options: Any,
) -> Solver:
    """A solver of ``fidelity`` for ``config`` at time step ``dt`` (s) and load R (Ohm).

    :param fluid: "uvlm" (default) or "none" (in vacuo), where the fidelity supports it.
    :param wake: "prescribed" (default) or "free", where the fidelity supports it.
    :param options: the fidelity's own keywords (e.g. ``uvlm_options``, ``cache_dir``).
    :raises ValueError: an unknown fidelity, or a fluid/wake model it does not support.
    """
    spec = fidelity_info(fidelity)
    if not isinstance(config, TailConfig):
        raise ValueError(f"config must be a TailConfig, got {type(config).__name__}")
    if fluid not in FLUID_MODELS:
        raise ValueError(f"fluid must be one of {FLUID_MODELS}, got {fluid!r}")
    if wake not in WAKE_MODELS:
        raise ValueError(f"wake must be one of {WAKE_MODELS}, got {wake!r}")
    if fluid not in spec.fluids or wake not in spec.wakes:
        raise ValueError(
            f"fidelity={fidelity!r} supports fluid in {spec.fluids} and wake in {spec.wakes}"
            f" (it approximates that model), got fluid={fluid!r}, wake={wake!r}"
        )
    return spec.build(config, dt, load_resistance_ohm, fluid=fluid, wake=wake, **options)


def _reference(config, dt, r, *, fluid, wake, **options):
    return CoupledSolver(config, r, dt, fluid=fluid, wake=wake, **options)


def _medium(config, dt, r, *, fluid, wake, **options):
    return medium_solver(config, r, dt, **options)


def _fast(config, dt, r, *, fluid, wake, **options):
    return FastCoupledSolver(config, r, dt, **options)


def _accurate(config, dt, r, *, fluid, wake, **options):
    return AccurateSolver(config, r, dt, **options)


register(Fidelity(
    "reference",
    "the nonlinear 3D UVLM, strongly coupled (Newton with the analytic fluid Jacobian); about one env step/s",
    _reference, FLUID_MODELS, WAKE_MODELS, variable_flow_speed=True,
))  # fmt: skip
register(Fidelity(
    "medium",
    "the reference with a coarsened far wake and a looser Newton tolerance: within ~1.4 % of it, "
    "2.5-7x faster",
    _medium, ("uvlm",), ("prescribed",), variable_flow_speed=True,
))  # fmt: skip
register(Fidelity(
    "fast",
    "the linearised frozen-wake UVLM, one linear solve per step (~500x faster); exact to first order, "
    "overstates the in-water resonance at large amplitude (docs/fast.md)",
    _fast, ("uvlm",), ("prescribed",),
))  # fmt: skip

register(Fidelity(
    "accurate",
    "the reference's nonlinear UVLM (displaced wake, deflected lattice) with one lattice per step at a "
    "velocity-extrapolated predictor, the interval in one numba call: within ~1 % of medium, 5x faster "
    "(docs/accurate.md)",
    _accurate, ("uvlm",), ("prescribed",), variable_time_step=True, variable_flow_speed=True,
))  # fmt: skip

#: The registered fidelities, in registration order.
FIDELITIES: tuple[str, ...] = tuple(_REGISTRY)
