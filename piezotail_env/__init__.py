"""piezotail: a flexible piezoelectric fish tail in water (UVLM + FE beam + circuit).

>>> import piezotail_env as pt
>>> cfg = pt.TailConfig()              # the paper's unimorph tail (Table 1)
>>> res = pt.simulate(cfg, frequency_hz=6.7, pitch_amplitude_deg=8.0,
...                   load_resistance_ohm=2e4, cycles=6)
>>> s = res.summary()                  # means over the last full cycles
"""

from piezotail_env._version import __version__
from piezotail_env.config import DEFAULT_RHO_INFINITY, PAPER_EI_N_M2, TailConfig
from piezotail_env.simulate import SimulationResult, default_time_step, simulate, steps_per_cycle

__all__ = [
    "DEFAULT_RHO_INFINITY",
    "PAPER_EI_N_M2",
    "SimulationResult",
    "TailConfig",
    "__version__",
    "default_time_step",
    "steps_per_cycle",
    "simulate",
]

from gymnasium.envs.registration import register as _register  # noqa: E402

_register(id="PiezoTail-v0", entry_point="piezotail_env.env:PiezoTailEnv", max_episode_steps=64)
