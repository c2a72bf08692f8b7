"""Wake models of the UVLM as strategies: how the stored wake moves (:class:`WakeConvection`) and
how the body sees it (:class:`WakeInfluence`). :class:`~piezotail_env.fluid.uvlm.solver.UVLMSolver`
holds one of each and never branches on a wake flag.

* :class:`PrescribedWake`: every wake line moves with the free stream, U dt per step;
* :class:`FreeWake`: every wake line moves with the local velocity (free stream + bound lattice +
  wake; forward Euler or Adams-Bashforth 2; all-pairs cost per step, optionally from the y <= 0
  half, with the far wake in float32 and with the wake frozen beyond ``free_rows``;
  :func:`free_wake_options` gives the converged settings);
* :class:`ExactWakeInfluence`: every stored ring acts on the body;
* :class:`CoarsenedWakeInfluence`: for the induced velocity on the body the rings are amalgamated
  into geometric groups (:func:`~piezotail_env.fluid.uvlm.wake.wake_groups`), each one ring with the
  group's mean circulation between its first and last line; the stored wake is unchanged (error ~
  coarsening^2, docs/medium.md).

Adding a wake model is one class here and one entry of :data:`WAKE_CONVECTIONS`
(docs/architecture.md).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from piezotail_env.fluid.uvlm.kernels import (
    coarse_wake_segment_count,
    coarse_wake_segments,
    induced_velocity,
    induced_velocity_cores,
    induced_velocity_single,
    near_wake_segments,
)
from piezotail_env.fluid.uvlm.wake import WakeBuffer, wake_groups

__all__ = [
    "LAMB_OSEEN_ALPHA",
    "WATER_KINEMATIC_VISCOSITY_M2_S",
    "BLASIUS_ETA_99",
    "FREE_WAKE_CORE_RADIUS_CHORDS",
    "FREE_WAKE_FREE_LENGTH_CHORDS",
    "FREE_WAKE_STRIDE_CORES",
    "MIN_FREE_WAKE_REYNOLDS",
    "WAKE_CONVECTIONS",
    "CoarsenedWakeInfluence",
    "ExactWakeInfluence",
    "FreeWake",
    "PrescribedWake",
    "WakeConvection",
    "WakeInfluence",
    "free_wake_options",
    "make_convection",
    "trailing_edge_boundary_layer_m",
]


class WakeConvection(ABC):
    """How the stored wake lines move during one step."""

    name: ClassVar[str] = ""

    @abstractmethod
    def convect(
        self,
        wake: WakeBuffer,
        te_line: np.ndarray,
        bound_segments: np.ndarray,
        speed: float,
        dt: float,
        core2: float,
    ) -> np.ndarray:
        """Move the stored lines of ``wake`` in place over dt (s) and return where the body's
        shed line ``te_line`` (Ny+1, 3) goes (the new newest line; a new array).

        :param bound_segments: (7, S_b) the bound lattice at the step's converged geometry.
        :param speed: U_inf (m/s). :param core2: squared vortex-core radius (m^2).
        """


class PrescribedWake(WakeConvection):
    """Convection with the free stream: x += U dt for every line (cheap, the default)."""

    name = "prescribed"

    def convect(self, wake, te_line, bound_segments, speed, dt, core2):
        slots = wake.slots()
        if wake.count:
            wake.lines[slots, :, 0] += speed * dt
        new_line = te_line.copy()
        new_line[:, 0] += speed * dt
        return new_line


#: Lamb-Oseen vortex: its peak swirl lies at r = sqrt(4 alpha nu t), alpha = 1.25643 (the root of
#: 2 alpha + 1 = e^alpha); the core radius of a viscous vortex of age t.
LAMB_OSEEN_ALPHA = 1.25643
#: Kinematic viscosity of fresh water at 20 deg C (m^2/s), for a core that grows by viscous
#: diffusion (Table 1 gives the density, 1000 kg/m^3, of water at room temperature).
WATER_KINEMATIC_VISCOSITY_M2_S = 1.0e-6
#: Blasius boundary layer: u / U = 0.99 at eta = y sqrt(U / (nu x)) = 4.9099 (the similarity
#: solution of 2 f''' + f f'' = 0; tests/test_free_wake.py solves it).
BLASIUS_ETA_99 = 4.9099


def trailing_edge_boundary_layer_m(chord_m: float, speed_m_s: float, viscosity_m2_s: float) -> float:
    """The laminar (Blasius) boundary layer's 99 % thickness at the trailing edge, delta_99 =
    4.91 c / sqrt(Re_c), Re_c = U c / nu (m).

    The wake sheet's vorticity leaves the trailing edge spread over the two boundary layers, a
    shear layer about 2 delta_99 thick; a vortex core of radius delta_99 is the free wake's
    convection core with that physical basis (docs/validation.md; Re_c = 3.0e4 for Table 1's tail
    in water, laminar, delta_99 = 0.0285 c).
    """
    for name, value in (("chord_m", chord_m), ("speed_m_s", speed_m_s), ("viscosity_m2_s", viscosity_m2_s)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0.0 < value < math.inf):
            raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return BLASIUS_ETA_99 * chord_m / math.sqrt(speed_m_s * chord_m / viscosity_m2_s)


#: The free wake's body core (fraction of the chord): its filaments pass near the collocation
#: points as the sheet rolls up (docs/validation.md: 1e-3 c against 1e-2 c moves loads < 1.5 %).
FREE_WAKE_CORE_RADIUS_CHORDS = 1e-2
#: The free near wake of the converged free wake (chords); beyond it the wake is frozen
#: (docs/validation.md: freezing beyond 1 c moves thrust and harvest by < 0.2 % at k = 6, beyond
#: 0.5 c by 1 % at k = 4).
FREE_WAKE_FREE_LENGTH_CHORDS = 1.0
#: The largest spacing of the free lines at which the velocity is evaluated (``FreeWake(stride=)``),
#: in convection cores (docs/validation.md: at k = 11, 0.41 cores moves thrust and harvest by
#: < 0.1 %, 0.82 cores by 0.5 %).
FREE_WAKE_STRIDE_CORES = 0.4
#: The smallest chord Reynolds number U c / nu for which the free wake's boundary-layer core is
#: defined: below it delta_99 exceeds half the chord and the layer is not thin.
MIN_FREE_WAKE_REYNOLDS = 100.0


def free_wake_options(
    chord_m: float, speed_m_s: float, dt: float, viscosity_m2_s: float = WATER_KINEMATIC_VISCOSITY_M2_S
) -> dict:
    """``UVLMSolver`` options of the converged free wake (docs/validation.md, "A convection core with
    a physical basis"): the body core :data:`FREE_WAKE_CORE_RADIUS_CHORDS`, the convection core
    delta_99 of the trailing-edge boundary layer (:func:`trailing_edge_boundary_layer_m`), span
    symmetry, a frozen far wake beyond :data:`FREE_WAKE_FREE_LENGTH_CHORDS` chords, the velocity
    evaluated on free lines at most :data:`FREE_WAKE_STRIDE_CORES` cores apart, and the far wake in
    float32, for the convection and for the body (docs/validation.md, "Affordable settings").

    :param dt: the solver's time step (s), which sets the rows of the free near wake.
    """
    reynolds = speed_m_s * chord_m / viscosity_m2_s
    if not reynolds >= MIN_FREE_WAKE_REYNOLDS:
        raise ValueError(f"a free wake needs a chord Reynolds number U c / nu >= {MIN_FREE_WAKE_REYNOLDS:g} "
                         f"(a thin trailing-edge boundary layer), got {reynolds:.3g}")  # fmt: skip
    core = trailing_edge_boundary_layer_m(chord_m, speed_m_s, viscosity_m2_s) / chord_m
    row = speed_m_s * dt
    rows = max(1, math.ceil(FREE_WAKE_FREE_LENGTH_CHORDS * chord_m / row - 1e-9))
    stride = max(1, math.floor(FREE_WAKE_STRIDE_CORES * core * chord_m / row + 1e-9))
    return {
        "core_radius": FREE_WAKE_CORE_RADIUS_CHORDS,
        "convection_core_radius": core,
        "far_wake_single_precision": True,
        "wake": FreeWake(span_symmetry=True, single_precision=True, free_rows=rows, stride=stride),
    }


class FreeWake(WakeConvection):
    """Convection with the local velocity: free stream + bound + wake at every wake vertex and the
    shed line (all pairs), by forward Euler or the second-order Adams-Bashforth rule.

    :param span_symmetry: evaluate the velocity at the vertices with y <= 0 of each line and
        mirror it, (u, v, w)(x, -y, z) = (u, -v, w)(x, y, z): exact for the model's symmetric
        vortex system (:class:`~piezotail_env.fluid.uvlm.lattice.SpanMirror`); 6 of 11 vertices
        of the paper's lines.
    :param single_precision: the wake segments that do not touch the shed line in float32
        (:func:`~piezotail_env.fluid.uvlm.kernels.induced_velocity_single`, three times the
        throughput; the bound lattice and the segments on the shed line, which sit within a row
        of the trailing edge, stay float64).
    :param scheme: "euler" (x += dt v^n, first order) or "ab2" (x += dt ((1 + w/2) v^n - w/2
        v^{n-1}), w = dt / dt_prev, second order; a line's first move, from the shed line, is
        Euler's). The history is kept per buffer slot and dropped when the wake is reset.

    :param core_growth_viscosity: None (default): every wake segment convects with the solver's
        convection core r_0. A kinematic viscosity nu (m^2/s, e.g.
        :data:`WATER_KINEMATIC_VISCOSITY_M2_S`): each wake segment's core grows with its age tau
        as a Lamb-Oseen vortex's, r_c^2 = r_0^2 + 4 alpha nu tau (alpha =
        :data:`LAMB_OSEEN_ALPHA`; the laminar law of OpenFAST OLAF's core spreading with its
        eddy-viscosity factor delta = 1), for the convection only. A line's age counts from the
        step it was shed; a streamwise segment has the mean age of its two lines. Float64 only.

    :param free_rows: None (default): every stored line is free. An integer n >= 1: only the shed
        line and the n newest stored lines move with the local velocity; the older lines, a
        frozen far wake, move with the free stream (x += U dt, as :class:`PrescribedWake`'s) but
        still act on the free ones and on the body. The wake-wake cost per step falls from
        (count + 1) to (n + 1) target lines (OLAF's ``nNWPanelsFree``, whose frozen part moves
        with a decaying mean induced velocity instead; docs/validation.md). n >= the wake's
        capacity is the all-free wake, bit for bit.

    :param stride: 1 (default): the local velocity is evaluated at every free line. An integer
        s > 1: at the shed line, every s-th stored line and the last free line only, and linearly
        interpolated along the line index in between (where the rows lie much closer together
        than the vortex core, the velocity varies smoothly from row to row;
        :func:`free_wake_options` sets s from the core, docs/validation.md).

    After each :meth:`convect`, :attr:`peak_speed` is the largest speed (m/s) of any wake vertex or
    shed-line vertex in that step: a blow-up diagnostic (docs/validation.md).
    """

    name = "free"
    SCHEMES = ("euler", "ab2")

    def __init__(
        self,
        span_symmetry: bool = False,
        single_precision: bool = False,
        scheme: str = "euler",
        core_growth_viscosity: float | None = None,
        free_rows: int | None = None,
        stride: int = 1,
    ) -> None:
        if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
            raise ValueError(f"stride must be an integer >= 1 (free lines per velocity evaluation), "
                             f"got {stride!r}")  # fmt: skip
        self.stride = int(stride)
        if free_rows is not None and (
            isinstance(free_rows, bool) or not isinstance(free_rows, (int, np.integer)) or free_rows < 1
        ):
            raise ValueError(f"free_rows must be an integer >= 1 (wake rows that move freely) or None, "
                             f"got {free_rows!r}")  # fmt: skip
        self.free_rows = None if free_rows is None else int(free_rows)
        if scheme not in self.SCHEMES:
            raise ValueError(f"scheme must be one of {self.SCHEMES}, got {scheme!r}")
        if core_growth_viscosity is not None:
            nu = core_growth_viscosity
            if isinstance(nu, bool) or not isinstance(nu, (int, float)) or not 0.0 <= nu <= 1.0:
                raise ValueError(f"core_growth_viscosity must be a kinematic viscosity in [0, 1] m^2/s "
                                 f"or None, got {core_growth_viscosity!r}")  # fmt: skip
            if single_precision:
                raise ValueError(
                    "core_growth_viscosity needs single_precision=False (the grown cores are float64)"
                )
        self.core_growth_viscosity = None if core_growth_viscosity is None else float(core_growth_viscosity)
        self._age = np.zeros(0)  # (capacity,) the age (s) of the line in each slot
        self._age_version = -2
        self.span_symmetry = bool(span_symmetry)
        self.single_precision = bool(single_precision)
        self.scheme = scheme
        self._prev: np.ndarray | None = None  # (capacity, Ny + 1, 3) the last velocity per slot
        self._has = np.zeros(0, dtype=bool)
        self._version = -2
        self._dt = 0.0
        #: the largest vertex speed (m/s) of the last convection (0 before the first)
        self.peak_speed = 0.0

    def velocity(self, wake: WakeBuffer, te_line: np.ndarray, bound_segments: np.ndarray, speed: float,
                 core2: float) -> np.ndarray:  # fmt: skip
        """The velocity (m/s) at the shed line and every stored line, ((count + 1) (Ny + 1), 3),
        newest first; the free stream (U, 0, 0) at the lines of a frozen far wake."""
        free = self.n_free(wake)
        if free < wake.count:
            out = np.zeros(((wake.count + 1) * (wake.ny + 1), 3))
            out[:, 0] = speed
            out[: (free + 1) * (wake.ny + 1)] = self._free_velocity(
                wake, te_line, bound_segments, speed, core2, free
            )
            return out
        return self._free_velocity(wake, te_line, bound_segments, speed, core2, wake.count)

    def n_free(self, wake: WakeBuffer) -> int:
        """How many of the stored lines move freely (the rest are the frozen far wake)."""
        return wake.count if self.free_rows is None else min(wake.count, self.free_rows)

    def evaluated_lines(self, free: int) -> np.ndarray:
        """The lines of 0..``free`` at which the velocity is evaluated: every :attr:`stride`-th and
        the last, ascending (line 0 is the shed line)."""
        return np.unique(np.append(np.arange(0, free + 1, self.stride), free))

    def _free_velocity(self, wake: WakeBuffer, te_line: np.ndarray, bound_segments: np.ndarray,
                       speed: float, core2: float, free: int) -> np.ndarray:  # fmt: skip
        """The local velocity (m/s) at the shed line and the ``free`` newest stored lines,
        ((free + 1) (Ny + 1), 3), induced by the bound lattice and the whole wake (evaluated at the
        :meth:`evaluated_lines`, interpolated linearly along the line index in between)."""
        at = self.evaluated_lines(free)
        npl = wake.ny + 1
        lines = np.concatenate([te_line[None], wake.lines[wake.slots()[at[1:] - 1]]], axis=0)
        half = (npl + 1) // 2 if self.span_symmetry else npl  # j = 0 .. Ny/2: y <= 0
        pts = np.ascontiguousarray(lines[:, :half].reshape(-1, 3))
        vel = np.zeros_like(pts)
        vel[:, 0] = speed
        induced_velocity(pts, bound_segments, core2, vel)
        near, far = wake.segments(te_line)
        if self.core_growth_viscosity is not None:
            if near.shape[1]:  # an empty wake has no segments (and no ages)
                for segments, cores in zip((near, far), self._grown_cores(wake, core2), strict=True):
                    if segments.shape[1]:
                        induced_velocity_cores(pts, segments, cores, vel)
        else:
            if near.shape[1]:
                induced_velocity(pts, near, core2, vel)
            if far.shape[1]:
                self._far_velocity(pts, far, core2, vel)
        vel = vel.reshape(len(at), half, 3)
        if len(at) < free + 1:  # a stride: linear in the line index between evaluated lines
            m = np.arange(free + 1)
            i = np.minimum(np.searchsorted(at, m, side="right") - 1, len(at) - 2)
            w = ((m - at[i]) / (at[i + 1] - at[i]))[:, None, None]
            vel = (1.0 - w) * vel[i] + w * vel[i + 1]
        if not self.span_symmetry:
            return vel.reshape(-1, 3)
        full = np.empty((free + 1, npl, 3))
        full[:, :half] = vel
        mirrored = vel[:, : npl - half][:, ::-1]  # j > Ny/2 from Ny - j
        full[:, half:] = mirrored
        full[:, half:, 1] *= -1.0
        if npl % 2:  # the vertex on y = 0: v = 0 by symmetry
            full[:, half - 1, 1] = 0.0
        return full.reshape(-1, 3)

    def _far_velocity(self, pts: np.ndarray, far: np.ndarray, core2: float, vel: np.ndarray) -> None:
        """Add the far wake's velocity at ``pts`` to ``vel`` (float32 when ``single_precision``)."""
        if self.single_precision:
            induced_velocity_single(pts, np.ascontiguousarray(far, dtype=np.float32), core2, vel)
        else:
            induced_velocity(pts, far, core2, vel)

    def line_ages(self, wake: WakeBuffer) -> np.ndarray:
        """The age (s) of wake lines 0..count (line 0, the shed line, is 0), newest first."""
        ages = np.zeros(wake.count + 1)
        if self._age.size == wake.capacity:
            ages[1:] = self._age[wake.slots()]
        return ages

    def _grown_cores(self, wake: WakeBuffer, core2: float) -> tuple[np.ndarray, np.ndarray]:
        """Squared cores (m^2) of the near and far segments of ``wake.segments`` (their order:
        spanwise legs of lines 0 | 1..count, then streamwise legs of rings 1 | 2..count)."""
        nu = self.core_growth_viscosity
        assert nu is not None
        grow = 4.0 * LAMB_OSEEN_ALPHA * nu
        line = core2 + grow * self.line_ages(wake)  # (count + 1,)
        ring = 0.5 * (line[:-1] + line[1:])  # rings 1..count, between lines m - 1 and m
        nc = wake.ny
        near = np.concatenate([np.full(nc, line[0]), np.full(nc + 1, ring[0])])
        far = np.concatenate([np.repeat(line[1:], nc), np.repeat(ring[1:], nc + 1)])
        return near, far

    def convect(self, wake, te_line, bound_segments, speed, dt, core2):
        slots = wake.slots()
        npl = wake.ny + 1
        growing = self.core_growth_viscosity is not None
        if growing and (wake.version != self._age_version + 1 or self._age.size != wake.capacity):
            # a wake met for the first time, or reset: line m is taken to be m steps old
            self._age = np.zeros(wake.capacity)
            self._age[slots] = (np.arange(wake.count) + 1.0) * dt
        vel = self.velocity(wake, te_line, bound_segments, speed, core2)
        if growing:
            self._age[slots] += dt  # every stored line a step older; the shed line, in the next slot, dt
            self._age[(wake.head + 1) % wake.capacity] = dt
            self._age_version = wake.version
        self.peak_speed = float(np.sqrt(np.max(np.einsum("ij,ij->i", vel, vel))))
        v_lines = vel[npl:].reshape(wake.count, npl, 3)
        if self.scheme == "euler":
            if wake.count:
                wake.lines[slots] += dt * v_lines
            return te_line + dt * vel[:npl]
        if self._prev is None or self._prev.shape[:2] != (wake.capacity, npl):
            self._prev = np.zeros((wake.capacity, npl, 3))
            self._has = np.zeros(wake.capacity, dtype=bool)
        if wake.version != self._version + 1:  # a reset (or another wake): no history
            self._has[:] = False
        if wake.count:
            w = dt / self._dt if self._dt > 0.0 else 1.0
            has = self._has[slots]
            step = dt * v_lines
            step[has] = dt * ((1.0 + 0.5 * w) * v_lines[has] - 0.5 * w * self._prev[slots[has]])
            wake.lines[slots] += step
            self._prev[slots] = v_lines
            self._has[slots] = True
        nxt = (wake.head + 1) % wake.capacity  # where the shed line goes
        self._prev[nxt] = vel[:npl]
        self._has[nxt] = True
        self._version = wake.version
        self._dt = dt
        return te_line + dt * vel[:npl]


#: Wake convection models by name (``UVLMSolver(wake=...)``).
WAKE_CONVECTIONS: dict[str, type[WakeConvection]] = {"prescribed": PrescribedWake, "free": FreeWake}


def make_convection(wake: str | WakeConvection) -> WakeConvection:
    """A :class:`WakeConvection` from its name (or the object itself)."""
    if isinstance(wake, WakeConvection):
        return wake
    if wake not in WAKE_CONVECTIONS:
        raise ValueError(f"wake must be one of {tuple(WAKE_CONVECTIONS)}, got {wake!r}")
    return WAKE_CONVECTIONS[wake]()


class WakeInfluence(ABC):
    """Which segments of the stored wake act on the body."""

    @abstractmethod
    def segments(self, wake: WakeBuffer, te_line: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(near (7, S_near), far (7, S_far)): the segments touching wake line 0 = ``te_line``
        (they move with the body) and the rest, as the body sees them. Views into work arrays,
        overwritten by the next call; both empty for an empty wake."""


class ExactWakeInfluence(WakeInfluence):
    """Every stored ring acts on the body."""

    def segments(self, wake, te_line):
        return wake.segments(te_line)


class CoarsenedWakeInfluence(WakeInfluence):
    """The far wake amalgamated into geometric groups for its influence on the body.

    :param coarsening: a group is at most this fraction of its distance from the last collocation
        point long, in (0, 1] (0 would be :class:`ExactWakeInfluence`).
    :param row_m: length of a wake row, U dt (m). :param offset_m: distance from the last
        collocation point to wake line 0 (m).
    """

    def __init__(self, coarsening: float, row_m: float, offset_m: float) -> None:
        if not (0.0 < coarsening <= 1.0):
            raise ValueError(f"far_wake_coarsening must be in (0, 1], got {coarsening!r}")
        self.coarsening = float(coarsening)
        self._row_m = float(row_m)
        self._offset_m = float(offset_m)
        self._groups: dict[int, np.ndarray] = {}
        self._gbar: np.ndarray | None = None

    def groups(self, count: int) -> np.ndarray:
        """Group boundaries in rings (G + 1,) at ``count`` stored rings; group 0 is always ring 1
        alone (its near segments move with the body)."""
        st = self._groups.get(count)
        if st is None:
            st = wake_groups(count, self._row_m, self._offset_m, self.coarsening)
            if st[1] != 1:
                st = np.insert(st, 1, 1)
            self._groups[count] = st
        return st

    def segments(self, wake, te_line):
        if wake.count <= 1:
            return wake.segments(te_line)
        if self._gbar is None or self._gbar.shape != (wake.capacity, wake.ny):
            self._gbar = np.zeros((wake.capacity, wake.ny))
        near = wake.near_buffer
        near_wake_segments(np.ascontiguousarray(te_line), wake.lines, wake.gamma, wake.head, wake.count, near)
        st = self.groups(wake.count)
        n_far = coarse_wake_segment_count(len(st) - 1, wake.ny)
        far = wake.far_buffer(n_far)
        coarse_wake_segments(wake.lines, wake.gamma, wake.head, st, self._gbar, far)
        return near, far
