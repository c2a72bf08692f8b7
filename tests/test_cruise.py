"""The cruise task: a body propelled by the tail, m dU/dt = T - D(U), whose speed the solver swims
at, a target speed held in segments, and the reward on the speed error and the net power."""

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import piezotail_env  # noqa: F401  (registers PiezoTail-v0)
from agents.rules import THRUST_13HZ_N, CruiseRule
from piezotail_env.tasks import CruiseTask, RewardScales, body_speed_after, make_task, mean_speed_error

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


def _step(task, thrust=0.6, duration=0.125, p_in=0.9, p_h=0.02):
    stats = {"thrust_n": thrust, "duration_s": duration, "input_power_w": p_in, "harvested_power_w": p_h}
    return task.reward(stats, 0.0, SCALES)


def test_the_reward_is_the_cost_over_the_step_per_tenth_of_a_second():
    """speed_weight x the step's mean speed error + effort_weight x the net power, times dt / 0.1 s;
    the speed integrates the momentum balance over the step."""
    task = make_task("cruise", speed_weight=4.0, effort_weight=0.2, body_drag_n=0.3, body_time_constant_s=1.0)
    task.reset(np.random.default_rng(0))
    u0, target = task.speed_m_s, task.target_m_s
    r, terms = _step(task)
    k, m = 0.3 / U_REF**2, 2.0 * 0.3 * 1.0 / U_REF
    u1 = body_speed_after(u0, 0.6, 0.125, k, m)
    assert task.speed_m_s == pytest.approx(u1, rel=1e-12) and u1 > u0
    error = mean_speed_error(u0, 0.6, 0.125, k, m, target, CruiseTask.SPEED_BOUNDS)
    assert min(abs(u0 - target), abs(u1 - target)) <= error <= max(abs(u0 - target), abs(u1 - target))
    assert terms["speed"] == pytest.approx(-4.0 * 1.25 * error / U_REF, rel=1e-12)
    assert terms["net_power"] == pytest.approx(-0.2 * 1.25 * (0.9 - 0.02) / SCALES.power_w, rel=1e-12)
    assert r == pytest.approx(terms["speed"] + terms["net_power"], rel=1e-12)
    assert task.info() == {"speed_m_s": u1, "target_speed_m_s": target, "elapsed_s": 0.125}
    task.speed_m_s = 0.16
    _step(task, thrust=-1.0, duration=5.0)
    assert task.speed_m_s == CruiseTask.SPEED_BOUNDS[0]  # held within the bounds the wake is sized for
    task.speed_m_s = 0.3
    task.reset(np.random.default_rng(0))
    task.speed_m_s = 0.3
    _step(task, thrust=float("nan"))
    assert task.speed_m_s == 0.3  # a non-finite thrust never reaches the solver


@pytest.mark.parametrize(("speed", "thrust", "target"), [(0.25, 0.6, 0.3), (0.25, 0.6, 0.4), (0.4, 0.05, 0.3),
                                                         (0.3, 0.248, 0.3), (0.35, -0.3, 0.2)])  # fmt: skip
def test_the_mean_speed_error_is_the_integral_of_the_momentum_balance(speed, thrust, target):
    """Against an independent integration: RK45 of m dU/dt = T - k U^2 with |U - U*| as a second
    state, to 1e-12."""
    k, m, dur = 0.3 / U_REF**2, 1.8, 0.3

    def rhs(t, y):
        return [(thrust - k * y[0] ** 2) / m, abs(y[0] - target)]

    sol = solve_ivp(rhs, (0.0, dur), [speed, 0.0], rtol=1e-12, atol=1e-14)
    expected = sol.y[1, -1] / dur
    got = mean_speed_error(speed, thrust, dur, k, m, target, (0.0, 10.0))
    assert got == pytest.approx(expected, rel=1e-6, abs=1e-10)


def test_one_long_step_costs_what_two_half_steps_cost():
    """The return is the time integral of the cost: splitting a step (the same thrust and powers)
    changes neither the reward summed over the parts nor the speed reached."""
    whole, halves = (make_task("cruise") for _ in range(2))
    for task in (whole, halves):
        task.reset(np.random.default_rng(3))
    r_whole, _ = _step(whole, thrust=0.5, duration=0.3)
    r_halves = sum(_step(halves, thrust=0.5, duration=0.15)[0] for _ in range(2))
    assert r_halves == pytest.approx(r_whole, rel=1e-7)  # Simpson on 8 intervals per part
    assert halves.speed_m_s == pytest.approx(whole.speed_m_s, rel=1e-12)


def test_the_episode_ends_after_its_swimming_time_and_counts_the_last_step_up_to_it():
    task = make_task("cruise", episode_duration_s=1.0)
    task.reset(np.random.default_rng(0))
    rewards = []
    while not task.truncated():
        rewards.append(_step(task, duration=0.3)[0])
        task.after_step(np.random.default_rng(1))
    assert len(rewards) == 4 and task.elapsed_s == pytest.approx(1.2)
    # the last step counts 0.1 s of its 0.3 s: a third of the net power of a whole step
    assert rewards[-1] / rewards[0] == pytest.approx(1 / 3, rel=0.2)  # the speed error differs a little
    twin = make_task("cruise", episode_duration_s=1.0)
    twin.reset(np.random.default_rng(0))
    for _ in range(3):
        _step(twin, duration=0.3)
        twin.after_step(np.random.default_rng(1))
    _, terms = _step(twin, duration=0.3)
    assert terms["net_power"] == pytest.approx(-0.2 * (0.1 / 0.1) * (0.9 - 0.02) / SCALES.power_w, rel=1e-12)


def test_the_target_is_held_for_a_time_within_its_range_and_observed():
    task = make_task("cruise", target_speed_range=(0.25, 0.4), target_hold_s=(0.3, 0.5))
    rng = np.random.default_rng(2)
    task.reset(np.random.default_rng(1))
    dt = 0.05
    values = []
    for _ in range(400):
        assert task.observation() == pytest.approx(task.target_m_s / U_REF - 1.0)
        values.append(task.target_m_s)
        _step(task, duration=dt)
        task.after_step(rng)
    values = np.array(values)
    assert values.min() >= 0.25 and values.max() <= 0.4
    held_s = dt * np.diff(np.flatnonzero(np.diff(values) != 0.0))
    # a level starts with the step after the one in which the last one's time ran out
    assert held_s.min() >= 0.3 - 1e-9 and held_s.max() <= 0.5 + dt + 1e-9


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"target_speed_range": (0.1, 0.3)}, "target_speed_range"),
    ({"target_speed_range": (0.3, 0.2)}, "target_speed_range"),
    ({"body_drag_n": 0.0}, "body_drag_n"),
    ({"body_time_constant_s": -1.0}, "body_time_constant_s"),
    ({"speed_weight": float("nan")}, "speed_weight"),
    ({"target_hold_s": (0.5, 0.2)}, "target_hold_s"),
    ({"episode_duration_s": 0.0}, "episode_duration_s"),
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
        assert obs[12] == pytest.approx(nxt["target_speed_m_s"] / U_REF - 1.0, abs=1e-6)  # the next step's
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
    for amp, thrust in THRUST_13HZ_N:
        u = U_REF * np.sqrt(thrust / env.unwrapped.task.body_drag_n)
        assert rule.feedforward_deg(u) == pytest.approx(amp, rel=1e-9)
