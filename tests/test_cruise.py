"""The cruise task: a body propelled by the tail, m dU/dt = T - D(U), whose speed the solver swims
at, a target speed held in segments, and the reward on the speed error and the net power."""

import gymnasium as gym
import numpy as np
import pytest
from schedules import held_levels
from scipy.integrate import solve_ivp

import piezotail_env  # noqa: F401  (registers PiezoTail-v0)
from agents.rules import CruiseRule
from piezotail_env.tasks import CruiseTask, RewardScales, body_speed_after, make_task

U_REF = 0.33
SCALES = RewardScales(thrust_n=0.44, power_w=0.44 * U_REF, harvest_w=1e-2)


@pytest.mark.parametrize(("speed", "thrust"), [(0.2, 0.5), (0.5, 0.1), (0.3, 0.3 * (0.3 / 0.33) ** 2),
                                               (0.3, 0.0), (0.3, -0.2), (0.05, -1.0)])  # fmt: skip
def test_the_body_speed_is_the_exact_solution_of_its_momentum_balance(speed, thrust):
    """Against an independent integration of m dU/dt = T - k U^2 (RK45 to 1e-11), stopped at rest."""
    k, m, dur = 0.3 / U_REF**2, 1.8, 0.7

    def rhs(t, u):
        return [(thrust - k * u[0] ** 2) / m]

    stop = lambda t, u: u[0]  # noqa: E731
    stop.terminal = True
    sol = solve_ivp(rhs, (0.0, dur), [speed], rtol=1e-11, atol=1e-13, events=stop)
    expected = 0.0 if sol.status == 1 else sol.y[0, -1]
    assert body_speed_after(speed, thrust, dur, k, m) == pytest.approx(expected, abs=1e-9)


def test_the_body_settles_where_thrust_balances_drag_and_steps_compose():
    k, m = 0.3 / U_REF**2, 1.8
    assert body_speed_after(0.2, 0.48, 60.0, k, m) == pytest.approx(np.sqrt(0.48 / k), rel=1e-12)
    two = body_speed_after(body_speed_after(0.25, 0.4, 0.3, k, m), 0.4, 0.2, k, m)
    assert two == pytest.approx(body_speed_after(0.25, 0.4, 0.5, k, m), rel=1e-12)


def test_the_reward_charges_the_speed_error_after_the_step_and_the_net_power():
    task = make_task("cruise", speed_weight=4.0, effort_weight=0.2, body_drag_n=0.3, body_time_constant_s=1.0)
    task.reset(np.random.default_rng(0))
    u0, target = task.speed_m_s, task.target_m_s
    stats = {"thrust_n": 0.6, "duration_s": 0.125, "input_power_w": 0.9, "harvested_power_w": 0.02}
    r, terms = task.reward(stats, 0.0, SCALES)
    m = 2.0 * 0.3 * 1.0 / U_REF
    u1 = body_speed_after(u0, 0.6, 0.125, 0.3 / U_REF**2, m)
    assert task.speed_m_s == pytest.approx(u1, rel=1e-12) and u1 > u0
    assert terms["speed"] == pytest.approx(-4.0 * abs(u1 - target) / U_REF, rel=1e-12)
    assert terms["net_power"] == pytest.approx(-0.2 * (0.9 - 0.02) / SCALES.power_w, rel=1e-12)
    assert r == pytest.approx(terms["speed"] + terms["net_power"], rel=1e-12)
    assert task.info() == {"speed_m_s": u1, "target_speed_m_s": target}
    task.speed_m_s = 0.16
    task.reward({**stats, "thrust_n": -1.0, "duration_s": 5.0}, 0.0, SCALES)
    assert task.speed_m_s == CruiseTask.SPEED_BOUNDS[0]  # held within the bounds the wake is sized for
    task.speed_m_s = 0.3
    task.reward({**stats, "thrust_n": float("nan")}, 0.0, SCALES)
    assert task.speed_m_s == 0.3  # a non-finite thrust never reaches the solver


def test_the_target_is_held_in_segments_within_its_range_and_observed():
    task = make_task("cruise", target_speed_range=(0.25, 0.4), demand_segment_steps=(3, 5))

    def observed():
        assert task.observation() == pytest.approx(task.target_m_s / U_REF - 1.0)

    targets, runs = held_levels(task, lambda: task.target_m_s, check=observed)
    assert targets.min() >= 0.25 and targets.max() <= 0.4
    assert runs.min() >= 3 and runs.max() <= 5


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"target_speed_range": (0.1, 0.3)}, "target_speed_range"),
    ({"target_speed_range": (0.3, 0.2)}, "target_speed_range"),
    ({"body_drag_n": 0.0}, "body_drag_n"),
    ({"body_time_constant_s": -1.0}, "body_time_constant_s"),
    ({"speed_weight": float("nan")}, "speed_weight"),
])  # fmt: skip
def test_bad_cruise_settings_name_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make("PiezoTail-v0", task="cruise", **kwargs)


def test_the_env_refuses_cruise_where_the_speed_cannot_change():
    with pytest.raises(ValueError, match=r"fidelity must be one of \('reference', 'medium', 'accurate'\)"):
        gym.make("PiezoTail-v0", task="cruise", fidelity="fast")
    with pytest.raises(ValueError, match="flow_speed_range must be None"):
        gym.make("PiezoTail-v0", task="cruise", flow_speed_range=(0.3, 0.4))


def _episode(env, seed, steps, action):
    obs, info = env.reset(seed=seed)
    rows = [(obs.copy(), info)]
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(action)
        assert not term
        rows.append((obs.copy(), info))
    return rows


def test_the_solver_swims_at_the_body_speed_that_the_thrust_sets():
    env = gym.make("PiezoTail-v0", task="cruise")
    strong = np.array([1.0, 0.2, 0.0])  # 12 deg, 8.6 Hz: ~1 N, far above the drag
    rows = _episode(env, 5, 6, strong)
    speeds = [info["speed_m_s"] for _, info in rows]
    assert np.all(np.diff(speeds) > 0.0)  # it accelerates
    for (obs, info), (_, nxt) in zip(rows[1:-1], rows[2:], strict=True):
        # the next step swims at the speed this one ended at
        assert nxt["flow_speed_m_s"] == pytest.approx(info["speed_m_s"], rel=1e-12)
        assert obs[13] == pytest.approx(info["speed_m_s"] / U_REF - 1.0, abs=1e-6)
        assert obs[12] == pytest.approx(env.unwrapped.task.target_m_s / U_REF - 1.0, abs=1e-6)
    # the reward's scales stay those of the episode's U_inf while the speed changes
    assert env.unwrapped.thrust_reference_n == pytest.approx(0.5 * 1000.0 * U_REF**2 * 0.09 * 0.09, rel=1e-3)


def test_an_episode_is_reproducible_from_its_seed_after_an_episode_at_other_speeds():
    env = gym.make("PiezoTail-v0", task="cruise")
    first = _episode(env, 11, 3, np.array([0.0, 0.5, 0.0]))
    _episode(env, 12, 4, np.array([1.0, 0.0, 0.0]))  # leaves the cached solver at another speed
    again = _episode(env, 11, 3, np.array([0.0, 0.5, 0.0]))
    for (o1, i1), (o2, i2) in zip(first, again, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert i1["thrust_n"] == i2["thrust_n"] and i1["speed_m_s"] == i2["speed_m_s"]


def test_the_rule_holds_the_target_speed():
    """Feedforward of the drag at the target plus proportional feedback: once a target has been
    held for 4 steps the speed is within 4 % of it."""
    env = gym.make("PiezoTail-v0", task="cruise")
    rule = CruiseRule(env)
    obs, info = env.reset(seed=1000)
    errors = []
    held = 0
    last_target = None
    for _ in range(40):
        obs, r, term, trunc, info = env.step(rule.predict(obs))
        held = held + 1 if info["target_speed_m_s"] == last_target else 0
        last_target = info["target_speed_m_s"]
        if held >= 4:
            errors.append(abs(info["speed_m_s"] / info["target_speed_m_s"] - 1.0))
    assert errors and max(errors) < 0.04
    # the feedforward inverts the thrust table it states
    for amp, thrust in CruiseRule.THRUST_13HZ_N:
        u = U_REF * np.sqrt(thrust / env.unwrapped.task.body_drag_n)
        assert rule.feedforward_deg(u) == pytest.approx(amp, rel=1e-9)
