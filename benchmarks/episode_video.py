"""Record an episode of PiezoTail-v0 as MP4 with Gymnasium's RecordVideo (needs the 'video' extra).

``python benchmarks/episode_video.py --out docs/figures [--fidelity accurate] [--steps 8]`` writes
``piezotail-episode-0.mp4`` (12 frames per flapping cycle: the tail and its wake sheet move) and a
PNG of one frame. The commands sweep the frequency from 5 to 11 Hz at 12 deg and 100 kOhm.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import piezotail_env  # noqa: F401  (registers PiezoTail-v0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--out", default="docs/figures", help="directory for the MP4 and PNG (default %(default)s)"
    )
    ap.add_argument("--fidelity", default="accurate", help="solver fidelity (default %(default)s)")
    ap.add_argument("--steps", type=int, default=8, help="env steps (flapping cycles) recorded (default 8)")
    args = ap.parse_args()
    from gymnasium.wrappers import RecordVideo

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = gym.make(
        "PiezoTail-v0", fidelity=args.fidelity, render_mode="rgb_array_list", render_frames_per_cycle=12
    )
    env = RecordVideo(env, str(out), episode_trigger=lambda i: i == 0, name_prefix="piezotail")
    env.reset(seed=0)
    base = env.unwrapped
    for i in range(args.steps):
        f = 5.0 + 6.0 * i / max(1, args.steps - 1)
        env.step(base.command_to_action(12.0, f, 1e5))
    env.close()
    frame_env = gym.make("PiezoTail-v0", fidelity=args.fidelity, render_mode="rgb_array")
    frame_env.reset(seed=0)
    for _ in range(3):
        frame_env.step(frame_env.unwrapped.command_to_action(12.0, 7.5, 1e5))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.imsave(out / f"frame_{args.fidelity}.png", np.asarray(frame_env.render()))
    print(f"wrote {out / 'piezotail-episode-0.mp4'} and {out / f'frame_{args.fidelity}.png'}")


if __name__ == "__main__":
    main()
