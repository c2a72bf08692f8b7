# RL Baselines3 Zoo settings for ppo on PiezoTail-v0 task=cruise; written by `python -m agents.zoo` from agents/hyperparams.py (do not edit by hand)
PiezoTail-v0:
  batch_size: 128
  clip_range: 0.2
  ent_coef: 0.0
  env_kwargs:
    task: cruise
  gae_lambda: 0.95
  gamma: 0.97
  learning_rate: 0.0003
  max_grad_norm: 0.5
  n_epochs: 10
  n_steps: 256
  n_timesteps: 20000
  normalize:
    clip_obs: 10.0
    clip_reward: 10.0
    norm_obs: true
    norm_reward: true
  policy: MlpPolicy
  policy_kwargs:
    log_std_init: -0.5
    net_arch:
      pi:
      - 64
      - 64
      vf:
      - 64
      - 64
  vf_coef: 0.5
