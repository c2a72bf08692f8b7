"""Root pitch kinematics theta(t) = theta_0 sin(omega t) (section 2), with an optional smooth start.

The paper starts the sinusoid impulsively at t = 0 (theta_t jumps from 0 to theta_0 omega). A run
that should reach its periodic steady state quickly - in vacuo, where nothing damps the start-up
transient of the 33 Hz bending mode - multiplies the amplitude by a C-infinity ramp s(t / T_r),
so theta and all its derivatives start from zero and join the sinusoid smoothly. After
T_r the motion is exactly the paper's sinusoid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["HarmonicPitch", "PitchController", "smooth_ramp", "smoothstep5"]


def smooth_ramp(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """C-infinity ramp s(tau) = 1 / (1 + exp(1/tau - 1/(1 - tau))) on (0, 1), 0 before, 1 after,
    and its first two derivatives. All derivatives vanish at both ends, so the start-up excites
    almost none of the beam's free vibration (its spectrum decays faster than any power)."""
    tau = np.atleast_1d(np.asarray(tau, dtype=np.float64))
    s = np.where(tau >= 1.0, 1.0, 0.0)
    ds = np.zeros_like(tau)
    dds = np.zeros_like(tau)
    inner = (tau > 0.0) & (tau < 1.0)
    t = tau[inner]
    z = 1.0 / t - 1.0 / (1.0 - t)
    sm = 1.0 / (1.0 + np.exp(np.clip(z, -700.0, 700.0)))
    p = sm * (1.0 - sm)
    z1 = -1.0 / t**2 - 1.0 / (1.0 - t) ** 2
    z2 = 2.0 / t**3 - 2.0 / (1.0 - t) ** 3
    d1 = -p * z1
    s[inner] = sm
    ds[inner] = d1
    dds[inner] = -(d1 * (1.0 - 2.0 * sm) * z1 + p * z2)
    return s, ds, dds


@dataclass(frozen=True)
class HarmonicPitch:
    """theta(t) = theta_0 s(t / T_r) sin(omega t + phase).

    :param amplitude_rad: pitch amplitude theta_0 (rad).
    :param frequency_hz: pitch frequency f = omega / 2 pi (Hz).
    :param ramp_time_s: duration T_r of the smooth start (s); 0 = the paper's impulsive start.
    :param phase_rad: phase of the sinusoid (rad).
    """

    amplitude_rad: float
    frequency_hz: float
    ramp_time_s: float = 0.0
    phase_rad: float = 0.0

    @property
    def omega(self) -> float:
        """Angular frequency (rad/s)."""
        return 2.0 * math.pi * self.frequency_hz

    @property
    def period_s(self) -> float:
        """Pitch period (s)."""
        return 1.0 / self.frequency_hz

    def evaluate(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(theta, theta_t, theta_tt) at times t (rad, rad/s, rad/s^2)."""
        t = np.asarray(t, dtype=np.float64)
        w = self.omega
        arg = w * t + self.phase_rad
        sn, cs = np.sin(arg), np.cos(arg)
        a = self.amplitude_rad
        if self.ramp_time_s > 0.0:
            tr = self.ramp_time_s
            s, ds, dds = smooth_ramp(t / tr)
            s, ds, dds = s.reshape(t.shape), ds.reshape(t.shape), dds.reshape(t.shape)
            ds = ds / tr
            dds = dds / tr**2
        else:
            s, ds, dds = np.ones_like(t), np.zeros_like(t), np.zeros_like(t)
        theta = a * s * sn
        theta_t = a * (ds * sn + s * w * cs)
        theta_tt = a * (dds * sn + 2.0 * ds * w * cs - s * w * w * sn)
        return theta, theta_t, theta_tt


def smoothstep5(tau: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Quintic ramp s = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1] (clamped), its first two
    derivatives and its integral S(tau) = int_0^tau s (S(1) = 1/2); used for command changes."""
    tau = np.asarray(tau, dtype=np.float64)
    tc = np.clip(tau, 0.0, 1.0)
    s = tc**3 * (10.0 + tc * (-15.0 + 6.0 * tc))
    ds = np.where((tau > 0.0) & (tau < 1.0), 30.0 * tc**2 * (1.0 - tc) ** 2, 0.0)
    dds = np.where((tau > 0.0) & (tau < 1.0), 60.0 * tc * (1.0 - tc) * (1.0 - 2.0 * tc), 0.0)
    integral = tc**4 * (2.5 + tc * (-3.0 + tc)) + np.maximum(tau - 1.0, 0.0)
    return s, ds, dds, integral


class PitchController:
    """Closed-loop root pitch theta = A(t) sin(phi(t)), phi_t = 2 pi f(t), for control.

    A new command (amplitude, frequency) is reached smoothly and phase-continuously: over a
    transition of duration ``T_tr`` the amplitude and the frequency follow a quintic ramp, so theta,
    theta_t and theta_tt stay continuous and bounded (no impulsive hub acceleration); the phase
    integrates the frequency exactly. Nothing is generated in advance: :meth:`command` may be called
    at any time with the next command.

    :param amplitude_rad: initial amplitude (rad). :param frequency_hz: initial frequency (Hz).
    :param phase_rad: initial phase (rad).
    """

    def __init__(self, amplitude_rad: float, frequency_hz: float, phase_rad: float = 0.0) -> None:
        self.t0 = 0.0
        self.phase0 = float(phase_rad)
        self.a0 = self.a1 = float(amplitude_rad)
        self.f0 = self.f1 = float(frequency_hz)
        self.t_tr = 0.0

    def command(self, t: float, amplitude_rad: float, frequency_hz: float, transition_s: float) -> None:
        """From time t, move to the new amplitude and frequency over ``transition_s`` seconds."""
        a_now, f_now, phase_now = self.amplitude(t), self.frequency(t), self.phase(t)
        self.t0, self.phase0 = float(t), float(phase_now)
        self.a0, self.f0 = float(a_now), float(f_now)
        self.a1, self.f1 = float(amplitude_rad), float(frequency_hz)
        self.t_tr = max(float(transition_s), 0.0)

    def _tau(self, t):
        if self.t_tr <= 0.0:
            return np.full_like(np.asarray(t, dtype=np.float64), 2.0)
        return (np.asarray(t, dtype=np.float64) - self.t0) / self.t_tr

    def amplitude(self, t):
        s, _, _, _ = smoothstep5(self._tau(t))
        return self.a0 + (self.a1 - self.a0) * s

    def frequency(self, t):
        s, _, _, _ = smoothstep5(self._tau(t))
        return self.f0 + (self.f1 - self.f0) * s

    def phase(self, t):
        """phi(t) = phi0 + 2 pi int_t0^t f (exact for the quintic ramp)."""
        t = np.asarray(t, dtype=np.float64)
        dt = t - self.t0
        if self.t_tr <= 0.0:
            return self.phase0 + 2.0 * math.pi * self.f1 * dt
        _, _, _, integ = smoothstep5(self._tau(t))
        return self.phase0 + 2.0 * math.pi * (self.f0 * dt + (self.f1 - self.f0) * self.t_tr * integ)

    def time_to_phase(self, t: float, phase_target: float) -> float:
        """Earliest time >= t at which phi reaches ``phase_target`` (phi is increasing).

        Closed form after the transition (phi linear there); inside it, Newton on phi (phi_t = 2 pi f
        > 0) safeguarded by bisection, to 1e-14 of the period.
        """
        t = float(t)
        if float(self.phase(t)) >= phase_target:
            return t
        t_end = self.t0 + self.t_tr
        if self.t_tr <= 0.0 or t >= t_end or float(self.phase(t_end)) <= phase_target:
            start = max(t, t_end) if self.t_tr > 0.0 else t
            return start + (phase_target - float(self.phase(start))) / (2.0 * math.pi * self.f1)
        lo, hi = t, t_end  # phi(lo) < target < phi(hi)
        x = lo
        tol = 1e-12 / max(self.f0, self.f1)
        for _ in range(100):
            err = float(self.phase(x)) - phase_target
            if err < 0.0:
                lo = x
            else:
                hi = x
            x_new = x - err / (2.0 * math.pi * float(self.frequency(x)))
            if not (lo <= x_new <= hi):
                x_new = 0.5 * (lo + hi)
            if abs(x_new - x) <= tol:
                return x_new
            x = x_new
        return x

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(theta, theta_t, theta_tt) at times t (rad, rad/s, rad/s^2)."""
        tau = self._tau(t)
        s, ds, dds, _ = smoothstep5(tau)
        inv = 1.0 / self.t_tr if self.t_tr > 0.0 else 0.0
        a = self.a0 + (self.a1 - self.a0) * s
        a_t = (self.a1 - self.a0) * ds * inv
        a_tt = (self.a1 - self.a0) * dds * inv * inv
        w = 2.0 * math.pi * (self.f0 + (self.f1 - self.f0) * s)
        w_t = 2.0 * math.pi * (self.f1 - self.f0) * ds * inv
        ph = self.phase(t)
        sn, cs = np.sin(ph), np.cos(ph)
        theta = a * sn
        theta_t = a_t * sn + a * w * cs
        theta_tt = a_tt * sn + 2.0 * a_t * w * cs + a * w_t * cs - a * w * w * sn
        return theta, theta_t, theta_tt
