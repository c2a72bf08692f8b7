"""PiezoTail-v0 refuses bad input with a clear error and runs in vector envs (issue 17, items 6-7)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import piezotail_env  # noqa: F401  (registers PiezoTail-v0)
from piezotail_env.env import PiezoTailEnv


@pytest.mark.parametrize("value", [float("inf"), float("nan"), True, 0.0, -1e-3, "0.01", 1e6])
def test_harvest_reference_must_be_a_finite_positive_power(value):
    with pytest.raises(ValueError, match=r"harvest_reference_w must be a finite number in \[1e-09, 1000\]"):
        PiezoTailEnv(harvest_reference_w=value)


def test_numpy_scalars_are_accepted_and_bools_refused():
    env = PiezoTailEnv(harvest_reference_w=np.float32(0.01), thrust_weight=np.float64(1.0),
                       steps_per_cycle=np.int64(48), cycles_per_step=np.float32(1.0),
                       demand_segment_steps=(np.int64(6), np.int32(16)))  # fmt: skip
    assert env.steps_per_cycle == 48 and isinstance(env.steps_per_cycle, int)
    for kwargs in ({"thrust_weight": True}, {"steps_per_cycle": np.bool_(True)}, {"cycles_per_step": False},
                   {"frequency_range_hz": (True, 13.0)}, {"frequency_range_hz": ("2", "13")},
                   {"steps_per_cycle": 48.0}, {"demand_segment_steps": (6.0, 16)}):  # fmt: skip
        name = next(iter(kwargs))
        with pytest.raises(ValueError, match=name):
            PiezoTailEnv(**kwargs)


@pytest.mark.parametrize(
    "action",
    [np.array(["1", "0", "0"]), np.array([1 + 0j, 0, 0]), np.array([True, False, True]), [None, 0, 0],
     np.zeros(4), [[0.0, 0.0, 0.0]], [np.nan, 0.0, 0.0], [np.inf, 0.0, 0.0]],
)  # fmt: skip
def test_actions_must_be_three_finite_real_numbers(action):
    env = gym.make("PiezoTail-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must"):
        env.step(action)
    with pytest.raises(ValueError, match="action must"):
        env.reset(options={"initial_action": action})


def test_integer_and_float32_actions_are_fine():
    env = gym.make("PiezoTail-v0")
    env.reset(seed=0)
    env.step([1, 0, -1])
    env.step(np.zeros(3, dtype=np.float32))


def test_step_before_reset_says_so_on_the_raw_env():
    with pytest.raises(RuntimeError, match=r"call reset\(\) before step\(\)"):
        PiezoTailEnv().step(np.zeros(3))


@pytest.mark.parametrize("options", ["x", 3, ["initial_action"], {"initial_actoin": [0, 0, 0]}, {"seed": 1}])
def test_reset_options_are_checked(options):
    env = PiezoTailEnv()
    with pytest.raises(ValueError, match="option"):
        env.reset(options=options)


def test_render_fps_of_the_class_is_that_of_a_default_instance():
    assert PiezoTailEnv.metadata["render_fps"] == PiezoTailEnv().metadata["render_fps"]


def test_max_episode_steps_follows_gymnasium():
    """-1 is Gymnasium's documented switch to drop the TimeLimit (accepted by design); 0 and other
    negative values are refused by Gymnasium's TimeLimit."""
    assert gym.make("PiezoTail-v0").spec.max_episode_steps == 64
    env = gym.make("PiezoTail-v0", max_episode_steps=-1)
    assert not any(isinstance(w, gym.wrappers.TimeLimit) for w in _wrappers(env))
    for bad in (0, -2):
        with pytest.raises(ValueError, match="max_episode_steps"):
            gym.make("PiezoTail-v0", max_episode_steps=bad)


def _wrappers(env):
    while isinstance(env, gym.Wrapper):
        yield env
        env = env.env


_VECTOR_SCRIPT = textwrap.dedent(
    """
    import sys
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv
    import gymnasium as gym
    method = sys.argv[1]
    venv = make_vec_env("piezotail_env:PiezoTail-v0", n_envs=2, vec_env_cls=SubprocVecEnv,
                        vec_env_kwargs={"start_method": method})
    obs = venv.reset()
    obs, rew, done, info = venv.step([[0.0, 0.0, 0.0]] * 2)
    venv.close()
    assert obs.shape == (2, 14), obs.shape
    import piezotail_env
    for env_id in ("PiezoTail-v0", "piezotail_env:PiezoTail-v0"):
        genv = gym.make_vec(env_id, num_envs=2, vectorization_mode="async", vector_kwargs={"context": method})
        obs, _ = genv.reset(seed=0)
        obs, *_ = genv.step([[0.0, 0.0, 0.0]] * 2)
        genv.close()
        assert obs.shape == (2, 14), obs.shape
    print("vector envs ok", method)
    """
)


@pytest.mark.parametrize("method", ["forkserver", "spawn"])
def test_documented_vector_env_forms_work_in_fresh_workers(method):
    """From ``python -c`` (no main module for the workers to re-import): SB3's SubprocVecEnv with the
    module-qualified id (README), Gymnasium's async vector env with either id."""
    res = subprocess.run([sys.executable, "-c", _VECTOR_SCRIPT, method], capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    assert f"vector envs ok {method}" in res.stdout


def test_the_input_power_observation_is_rarely_clipped():
    """Observation 7 over random commands on the default env stays inside the +-10 clip (it was
    clipped in 20 % of the steps before input_power_scale)."""
    env = gym.make("PiezoTail-v0")
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    clipped = 0
    for _ in range(300):
        obs, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        clipped += abs(obs[7]) >= 10.0
        if term or trunc:
            env.reset()
    assert clipped / 300 < 0.01
