"""Rendering of PiezoTail-v0: frames within a step show the motion, the wake is drawn for every
fidelity, and Gymnasium's RecordVideo records an episode (issue 17, item 8)."""

from __future__ import annotations

import importlib.util

import gymnasium as gym
import numpy as np
import pytest

import piezotail_env  # noqa: F401  (registers PiezoTail-v0)


def _coloured_pixels(frame: np.ndarray, x_from: float) -> int:
    """Pixels right of ``x_from`` (fraction of the width) that are neither grey nor white: the wake's
    colour map (the tail is black, the axes grey)."""
    part = frame[:, int(x_from * frame.shape[1]) :].astype(int)
    spread = part.max(axis=2) - part.min(axis=2)
    return int(np.count_nonzero(spread > 60))


def test_frames_within_a_step_show_the_tail_moving_and_leave_the_physics_alone():
    env = gym.make("PiezoTail-v0", render_mode="rgb_array_list", render_frames_per_cycle=6)
    env.reset(seed=3)
    assert len(env.render()) == 2 * 6  # the 2-cycle spin-up
    obs, *_ = env.step(np.zeros(3))
    frames = env.render()
    assert len(frames) == 6 and env.render() == []
    diffs = [
        np.abs(a.astype(int) - b.astype(int)).mean() for a, b in zip(frames[:-1], frames[1:], strict=True)
    ]
    assert min(diffs) > 0.05  # every frame differs: the tail is at another phase
    plain = gym.make("PiezoTail-v0")
    plain.reset(seed=3)
    obs_plain, *_ = plain.step(np.zeros(3))
    np.testing.assert_array_equal(obs, obs_plain)


@pytest.mark.parametrize("fidelity", ["fast", "accurate"])
def test_the_wake_is_drawn_for_every_fidelity(fidelity):
    env = gym.make("PiezoTail-v0", fidelity=fidelity, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.array([1.0, 0.0, 0.0]))
    frame = env.render()
    assert frame.shape == (360, 640, 3) and frame.dtype == np.uint8
    assert _coloured_pixels(frame, 0.5) > 500


def test_render_frames_per_cycle_is_checked():
    with pytest.raises(ValueError, match=r"render_frames_per_cycle must be an integer in \[1, 100\]"):
        gym.make("PiezoTail-v0", render_frames_per_cycle=0)


@pytest.mark.skipif(importlib.util.find_spec("moviepy") is None, reason="needs the 'video' extra (moviepy)")
def test_record_video_writes_an_episode(tmp_path):
    from gymnasium.wrappers import RecordVideo

    env = gym.make("PiezoTail-v0", render_mode="rgb_array_list", render_frames_per_cycle=4)
    env = RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda i: i == 0, name_prefix="tail")
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(3))
    env.close()
    videos = list((tmp_path / "videos").glob("tail-episode-0.mp4"))
    assert videos and videos[0].stat().st_size > 5_000


def test_reproduce_draws_the_wake_circulation_of_fig_4(tmp_path):
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from piezotail_env.config import TailConfig
    from piezotail_env.reproduce import FIG4_REDUCED_FREQUENCIES, _wake_figure

    saved = []

    def save(fig, name):
        fig.savefig(tmp_path / f"{name}.png")
        plt.close(fig)
        saved.append(name)

    _wake_figure(TailConfig(), tmp_path, 2, 1, False, plt, save)
    assert (
        saved == ["fig04_wake_circulation"]
        and (tmp_path / "fig04_wake_circulation.png").stat().st_size > 10_000
    )
    rows = list(csv.DictReader(open(tmp_path / "fig04_wake_circulation.csv")))
    panels = {(r["tail"], round(float(r["reduced_frequency"]), 2)) for r in rows}
    assert panels == {(t, k) for t in ("bare", "unimorph") for k in FIG4_REDUCED_FREQUENCIES}
    assert max(abs(float(r["circulation_m2_s"])) for r in rows) > 1e-4
