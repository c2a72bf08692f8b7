"""The RL Baselines3 Zoo files shipped in agents/zoo/: written from the hyperparameter data, accepted
by train.py's checks, and run by ``python -m rl_zoo3.train`` (slow)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.hyperparams import HYPERPARAMS, hyperparams_for
from agents.zoo import ENV_ID, N_TIMESTEPS, RESIDUAL, ZOO_DIR, zoo_yaml

ROOT = Path(__file__).resolve().parents[1]
PAIRS = [(algo, task) for algo, per_task in HYPERPARAMS.items() for task in per_task]


def test_every_algorithm_and_task_has_a_shipped_file_equal_to_the_data():
    shipped = sorted(p.name for p in ZOO_DIR.glob("*.yml"))
    assert shipped == sorted(
        [f"{a}_{t}.yml" for a, t in PAIRS] + [f"{a}_{t}_residual.yml" for a, t in RESIDUAL]
    )
    for algo, task in PAIRS:
        assert (ZOO_DIR / f"{algo}_{task}.yml").read_text() == zoo_yaml(algo, task), (
            f"agents/zoo/{algo}_{task}.yml is stale: run python -m agents.zoo"
        )
    for algo, task in RESIDUAL:
        assert (ZOO_DIR / f"{algo}_{task}_residual.yml").read_text() == zoo_yaml(algo, task, residual=True)


@pytest.mark.parametrize(("algo", "task"), list(RESIDUAL))
def test_a_residual_file_wraps_the_env_as_train_py_does(algo, task):
    entry = yaml.safe_load((ZOO_DIR / f"{algo}_{task}_residual.yml").read_text())[ENV_ID]
    ((path, kwargs),) = entry.pop("env_wrapper")[0].items()
    module, _, name = path.rpartition(".")
    import importlib

    from agents.envs import make_env

    wrapper = getattr(importlib.import_module(module), name)
    env = wrapper(make_env(task=task, env_kwargs={"fidelity": "fast"}), **kwargs)
    reference = make_env(task=task, env_kwargs={"fidelity": "fast"}, residual_scale=RESIDUAL[(algo, task)][0])
    try:
        assert env.observation_space == reference.observation_space
        np.testing.assert_array_equal(env.reset(seed=4)[0], reference.reset(seed=4)[0])
    finally:
        env.close()
        reference.close()
    assert entry.pop("n_timesteps") == RESIDUAL[(algo, task)][1]


@pytest.mark.parametrize(("algo", "task"), PAIRS)
def test_a_shipped_file_holds_the_settings_train_py_uses(algo, task):
    entry = yaml.safe_load((ZOO_DIR / f"{algo}_{task}.yml").read_text())[ENV_ID]
    assert entry.pop("env_kwargs") == {"task": task} and entry.pop("n_timesteps") == N_TIMESTEPS[task]
    if "noise_type" in entry:
        entry["action_noise"] = {"type": entry.pop("noise_type"), "sigma": entry.pop("noise_std")}
    assert hyperparams_for(task, entry, algo=algo) == HYPERPARAMS[algo][task]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("algo", "conf", "task"),
    [
        ("sac", "sac_tag.yml", "tag"),
        ("ppo", "ppo_tag.yml", "tag"),
        ("sac", "sac_thrust_tracking_residual.yml", "thrust_tracking"),
    ],
)
def test_rl_zoo_trains_on_the_shipped_file(algo, conf, task, tmp_path):
    pytest.importorskip("rl_zoo3")
    tiny = [f"task:'{task}'", "config:{'n_chordwise':4,'n_spanwise':4,'n_elements':4}", "steps_per_cycle:16",
            "spin_up_cycles:0.5", "cycles_per_step:0.25", "frequency_range_hz:(12.0,13.0)"]  # fmt: skip
    small = ["learning_starts:16", "batch_size:16"] if algo == "sac" else ["n_steps:16", "batch_size:16"]
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", ENV_ID, "--gym-packages",
           "piezotail_env", "-conf", str(ZOO_DIR / conf), "-n", "48", "-f", str(tmp_path),
           "--eval-freq", "-1", "--seed", "0", "--env-kwargs", *tiny, "--hyperparams", *small]  # fmt: skip
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    (run,) = (tmp_path / algo).iterdir()
    assert (run / f"{ENV_ID}.zip").is_file() and (run / ENV_ID / "vecnormalize.pkl").is_file()
    assert f"'task': '{task}'" in res.stdout
