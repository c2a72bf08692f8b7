"""The training callbacks (agents/callbacks.py) that change what a run records."""

from test_agents import tiny_env


def test_every_evaluation_of_the_callback_runs_the_same_episodes():
    """A fixed policy scores the same at each evaluation (SB3's EvalCallback alone would draw new
    episodes each time: different demands, a different return)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.callbacks import FixedEpisodesEvalCallback

    def results(cls, **kw):
        env = DummyVecEnv([lambda: tiny_env(task="thrust_tracking")])
        model = PPO("MlpPolicy", env, n_steps=8, batch_size=8, seed=0, device="cpu")
        model.set_logger(configure(None, []))
        cb = cls(DummyVecEnv([lambda: tiny_env(task="thrust_tracking")]), n_eval_episodes=1, eval_freq=1,
                 deterministic=True, verbose=0, **kw)  # fmt: skip
        cb.init_callback(model)
        returns = []
        for _ in range(2):
            cb.on_step()
            returns.append(float(cb.last_mean_reward))
        return returns

    fixed = results(FixedEpisodesEvalCallback, validation_seed=3)
    assert len(fixed) == 2 and fixed[0] == fixed[1]
    drawn = results(EvalCallback)
    assert drawn[0] != drawn[1]  # the test's premise: without the reseed the episodes differ
