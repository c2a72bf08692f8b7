# RL Baselines3 Zoo settings for sac on PiezoTail-v0 task=cruise; written by `python -m agents.zoo` from agents/hyperparams.py (do not edit by hand)
PiezoTail-v0:
  batch_size: 256
  buffer_size: 100000
  ent_coef: auto
  env_kwargs:
    task: cruise
  gamma: 0.97
  gradient_steps: 2
  learning_rate: 0.0003
  learning_starts: 500
  n_timesteps: 20000
  normalize:
    clip_obs: 10.0
    clip_reward: 10.0
    norm_obs: true
    norm_reward: true
  policy: MlpPolicy
  policy_kwargs:
    net_arch:
    - 256
    - 256
  tau: 0.005
  train_freq: 1
