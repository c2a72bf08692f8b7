"""Behaviour preserved across restructures: every fidelity's public outputs over a fixed matrix
(bare and unimorph, 3 frequencies, 2 loads, 8 deg, 3 cycles) and seeded env episodes per task
agree with the fixture recorded from the code before the solver seam (tests/fixtures/make_behaviour.py).

Histories and unchanged summary keys agree to 1e-10 relative. The summary keys whose definition
the cycle-statistics module settled (docs/model.md, "Cycle statistics") are checked against that
definition applied to the fixture's own histories, so they too are pinned to round-off. The env
episodes were re-recorded after a deliberate change (`make_behaviour.py --episodes-only`): every
observation (float32), reward and info entry agrees to round-off.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from fixtures.make_behaviour import FIXTURE, HISTORIES, env_episode, run_cases, simulate_case

from piezotail_env.diagnostics import window_statistics
from piezotail_env.solvers.base import Trajectory

RTOL = 1e-10
# the summary keys computed by diagnostics.window_statistics (redefined: step means, step-averaged V)
REDEFINED = {
    "thrust_n", "thrust_coefficient", "power_coefficient", "propulsive_efficiency", "input_power_w",
    "fluid_power_w", "propulsive_power_w", "harvested_power_w", "voltage_rms_v", "root_power_w",
    "damping_power_w", "energy_balance_residual", "mean_newton_iterations",
}  # fmt: skip
_DATA = np.load(FIXTURE, allow_pickle=False)
META = json.loads(str(_DATA["__meta__"]))
CASES = {name: (cfg, f, r, fid) for name, cfg, f, r, fid in run_cases()}
FAST_SUBSET = [n for n in CASES if n.endswith("/fast") or ("unimorph/6.7Hz/1e+05ohm" in n)]


def _close(a, b, rtol=RTOL, what=""):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    scale = max(float(np.max(np.abs(b))) if b.size else 0.0, 1e-300)
    err = float(np.max(np.abs(a - b))) / scale if b.size else 0.0
    assert err <= rtol, f"{what}: relative difference {err:.3g} > {rtol:g}"


def _fixture_summary_by_definition(name: str, cfg) -> dict:
    """The redefined summary keys from the fixture's own histories (the definitions of
    piezotail_env.diagnostics, applied here to the stored arrays)."""
    from piezotail_env.structure.beam import build_beam

    h = {k: _DATA[f"{name}/{k}"] for k in HISTORIES}
    t = h["time_s"]
    f, r = CASES[name][1], CASES[name][2]
    i0 = int(np.searchsorted(t, t[-1] - 2 / f - 1e-9 * (t[1] - t[0])))
    traj = Trajectory(
        q=_DATA[f"{name}/q"], v=_DATA[f"{name}/q_dot"], voltage=h["voltage_v"],
        root_torque=h["root_torque_n_m"],
        thrust=h["thrust_n"], lateral_force=h["lateral_force_n"], input_power=h["input_power_w"],
        fluid_power=h["fluid_power_w"], propulsive_power=h["propulsive_power_w"],
        newton_iterations=h["newton_iterations"], max_wake_circulation=h["max_wake_circulation_m2_s"],
    )  # fmt: skip
    window = Trajectory(**{k: v[i0 + 1 :] for k, v in vars(traj).items()})
    start = Trajectory(**{k: v[i0 : i0 + 1] for k, v in vars(traj).items()})
    st = window_statistics(
        window, h["theta_rad"][i0 + 1 :], start, float(h["theta_rad"][i0]), cfg, r, math.radians(8.0),
        damping=build_beam(cfg).damping, theta_dot=h["theta_dot_rad_s"][i0 + 1 :],
    )  # fmt: skip
    qa = 0.5 * cfg.fluid_density * cfg.freestream_speed_m_s**2 * cfg.span_m * cfg.chord_m
    p_in = st["input_power_w"]
    st["thrust_coefficient"] = st["thrust_n"] / qa
    st["power_coefficient"] = p_in / (qa * cfg.freestream_speed_m_s)
    st["propulsive_efficiency"] = st["propulsive_power_w"] / p_in if p_in != 0.0 else 0.0
    return st


def _check_case(name: str) -> None:
    cfg, f, r, fid = CASES[name]
    hist, q, q_dot, summ = simulate_case(cfg, f, r, fid)
    for k in HISTORIES:
        _close(hist[k], _DATA[f"{name}/{k}"], what=f"{name} {k}")
    _close(q, _DATA[f"{name}/q"], what=f"{name} q")
    _close(q_dot, _DATA[f"{name}/q_dot"], what=f"{name} q_dot")
    old = dict(zip(META["summary_keys"], _DATA[f"{name}/summary"], strict=True))
    assert set(old) == set(summ)
    by_def = _fixture_summary_by_definition(name, cfg)
    for k, v in summ.items():
        if k in REDEFINED:
            _close(v, by_def[k], what=f"{name} summary {k} (by its definition, from the fixture's histories)")
        elif math.isnan(old[k]):
            assert math.isnan(v), k
        else:
            _close(v, old[k], what=f"{name} summary {k}")


@pytest.mark.parametrize("name", FAST_SUBSET)
def test_simulate_outputs_unchanged(name):
    _check_case(name)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in CASES if n not in FAST_SUBSET])
def test_simulate_outputs_unchanged_whole_matrix(name):
    _check_case(name)


@pytest.mark.parametrize("episode", META["episodes"], ids=lambda e: e["name"])
def test_env_episodes_unchanged(episode):
    """The episodes were re-recorded when the env's steps came to end on the intended phase (the
    env's Version History); every observation, reward and info entry is pinned to round-off."""
    name = episode["name"]
    obs, rew, info, keys = env_episode(episode["task"], episode["fidelity"], episode["steps"])
    assert keys == episode["info_keys"]
    _close(obs, _DATA[f"{name}/obs"], rtol=1e-6, what=f"{name} observations (float32)")
    _close(rew, _DATA[f"{name}/reward"], what=f"{name} rewards")
    old_info = _DATA[f"{name}/info"]
    for j, k in enumerate(keys):
        if np.all(np.isnan(old_info[:, j])):
            assert np.all(np.isnan(info[:, j])), f"{name} info {k}"
        else:
            _close(info[:, j], old_info[:, j], what=f"{name} info {k}")
