"""Video out of the box: gymnasium's RecordVideo on MCAWaypoint-v0 (the ``video`` extra).

Skipped where moviepy is not installed: it is the optional ``video`` extra, outside ``.[dev]``.
``.ci/run`` installs it after the main test run and runs this file. GIFs need no extra
(``mca_gym.envs.rendering.save_gif``, tested in ``test_rendering.py``).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import mca_gym  # noqa: F401  (registers the environments)

pytest.importorskip(
    "moviepy", reason="moviepy is the optional 'video' extra (pip install -e '.[video]'); .ci/run installs it and runs this file"
)
imageio = pytest.importorskip("imageio")


def test_record_video_writes_a_playable_mp4(tmp_path):
    env = gym.make("MCAWaypoint-v0", render_mode="rgb_array", render_config={"width": 160, "height": 96})
    folder = tmp_path / "videos"
    env = gym.wrappers.RecordVideo(env, str(folder), episode_trigger=lambda k: True, video_length=12, disable_logger=True)
    env.reset(seed=0)
    for _ in range(12):
        env.step(np.array([1.0, 0.2], np.float32))
    env.close()
    videos = sorted(folder.glob("*.mp4"))
    assert len(videos) == 1
    frames = list(imageio.v3.imiter(videos[0]))
    assert len(frames) >= 12 and frames[0].shape == (96, 160, 3)  # the reset frame, then one a step
    assert not np.array_equal(frames[0], frames[-1])  # the vehicle moved
