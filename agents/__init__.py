"""Training and evaluation of agents on PiezoTail-v0: a thin layer over Stable-Baselines3.

* :mod:`agents.hyperparams`: PPO settings per task, as data.
* :mod:`agents.train`: the trainer behind ``train.py`` (VecNormalize, checkpoints, resume, Ctrl-C).
* :mod:`agents.evaluate`: seeded deterministic rollouts, tables, CSV/JSON, plots, GIF.
* :mod:`agents.baselines`: random and best-constant-command (grid search) policies.
* :mod:`agents.rollout`: the policy protocol (``predict(obs) -> action``) and the rollout loop.
* :mod:`agents.checkpoints`: run folders, atomic commits of a model with its statistics, verification.
* :mod:`agents.stopping`: SIGINT / SIGTERM as graceful stops, critical sections for the commits.
* :mod:`agents.envs`, :mod:`agents.callbacks`, :mod:`agents.cli_utils`: helpers.

See docs/training.md. Nothing heavy is imported here, so that vectorised workers start quickly.
"""
