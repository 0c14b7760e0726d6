"""The rgb_array picture: its framing (layout or follow camera), its options, and the GIF writer."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import mca_gym  # noqa: F401  (registers the environments)
from mca_gym.envs import formation_v0
from mca_gym.envs.rendering import Camera, RenderConfig, layout_extent, save_gif, save_trajectory_png

BACKGROUND = np.array((245, 245, 240))
VEHICLE = np.array((200, 40, 40))


def _drawn_box(frame: np.ndarray) -> tuple[int, int, int, int]:
    """(top, bottom, left, right) pixel rows/columns of everything that is not background."""
    rows, cols = np.nonzero(np.any(frame != BACKGROUND, axis=-1))
    return rows.min(), rows.max(), cols.min(), cols.max()


@pytest.mark.parametrize("env_id", ["MCAWaypoint-v0", "MCAWaypointCorridor-v0", "MCAWaypointDynamic-v0"])
def test_layout_camera_centres_and_fills_the_frame(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    h, w = frame.shape[:2]
    top, bottom, left, right = _drawn_box(frame)
    # centred: equal room above and below, left and right (within a few pixels)
    assert abs(top - (h - 1 - bottom)) <= 6 and abs(left - (w - 1 - right)) <= 6
    # fitted: the layout spans the frame along one axis, up to the margin (3 m of ~50-100 m)
    assert max((bottom - top) / h, (right - left) / w) > 0.85
    env.close()


def test_layout_camera_maps_the_extent_inside_the_frame():
    env = gym.make("MCAWaypoint-v0", render_mode="rgb_array").unwrapped
    env.reset(seed=4)
    lo, hi = layout_extent(env)
    cam = Camera.fit(lo, hi, (300, 200), margin=2.0)
    (x0, y0), (x1, y1) = cam.px(*lo), cam.px(*hi)
    assert 0 <= x0 < x1 < 300 and 0 <= y1 < y0 < 200  # y points up, rows down
    # worked by hand: scale = min(300 / (dx + 4), 200 / (dy + 4)) pixels per metre
    dx, dy = hi - lo
    assert cam.scale == pytest.approx(min(300 / (dx + 4.0), 200 / (dy + 4.0)))
    assert cam.px(*((lo + hi) / 2)) == (150, 100)


def test_follow_camera_keeps_the_vehicle_at_the_centre_and_at_scale():
    cfg = {"camera": "follow", "view": 20.0, "width": 400, "height": 300}
    env = gym.make("MCAWaypoint-v0", render_mode="rgb_array", render_config=cfg)
    env.reset(seed=2)
    for _ in range(30):
        env.step(np.array([1.0, 0.3], np.float32))
    frame = env.render()
    assert frame.shape == (300, 400, 3)
    rows, cols = np.nonzero(np.all(frame == VEHICLE, axis=-1))
    # the vehicle's outline (radius R_R = 1.2 m at 400 px / 20 m = 24 px) is centred on the frame
    assert abs((rows.min() + rows.max()) / 2 - 150) <= 2 and abs((cols.min() + cols.max()) / 2 - 200) <= 2
    assert rows.max() - rows.min() == pytest.approx(2 * 24, abs=3)
    env.close()


def test_formation_env_takes_a_render_config():
    env = formation_v0.parallel_env(render_mode="rgb_array", render_config=RenderConfig(width=200, height=120))
    env.reset(seed=0)
    assert env.render().shape == (120, 200, 3)
    env.close()


@pytest.mark.parametrize(
    "cfg,field",
    [
        ({"camera": "orbit"}, "camera"),
        ({"width": 0}, "width"),
        ({"height": 10**9}, "height"),
        ({"width": 100.5}, "width"),
        ({"view": 0.0}, "view"),
        ({"view": float("nan")}, "view"),
        ({"margin": -1.0}, "margin"),
        ({"margin": "3"}, "margin"),
        ({"zoom": 2}, "zoom"),
    ],
)
def test_bad_render_config_is_one_value_error_naming_the_field(cfg, field):
    with pytest.raises(ValueError, match=field):
        gym.make("MCAWaypoint-v0", render_mode="rgb_array", render_config=cfg)
    with pytest.raises(ValueError, match=field):
        formation_v0.parallel_env(render_config=cfg)


def test_save_gif_writes_a_looping_animation(tmp_path):
    env = gym.make("MCAWaypoint-v0", render_mode="rgb_array", render_config={"width": 64, "height": 48})
    env.reset(seed=0)
    frames = []
    for k in range(5):  # the env's frame with a marker that moves, so that no two frames are equal
        frame = env.render()
        frame[2:6, 4 * k : 4 * k + 4] = (0, 0, 0)
        frames.append(frame)
    path = tmp_path / "run.gif"
    save_gif(frames, path, fps=5)
    with Image.open(path) as im:
        assert im.n_frames == 5 and im.size == (64, 48) and im.info["loop"] == 0 and im.info["duration"] == 200
        for k in range(5):  # few colours: the palette holds every rendered frame exactly
            im.seek(k)
            np.testing.assert_array_equal(np.asarray(im.convert("RGB")), frames[k])
    env.close()


@pytest.mark.parametrize(
    "frames,fps,match",
    [([], 10, "at least one frame"), ([np.zeros((4, 4), np.uint8)], 10, "frame 0"), ([np.zeros((4, 4, 3))], 10, "frame 0"),
     ([np.zeros((4, 4, 3), np.uint8)], 0.0, "fps")],
)
def test_save_gif_rejects_bad_input(tmp_path, frames, fps, match):
    with pytest.raises(ValueError, match=match):
        save_gif(frames, tmp_path / "x.gif", fps=fps)
    assert not (tmp_path / "x.gif").exists()


def test_save_trajectory_png_frames_the_extent_it_is_given(tmp_path, monkeypatch):
    import matplotlib.figure

    limits = []
    real_savefig = matplotlib.figure.Figure.savefig

    def savefig(fig, *args, **kwargs):
        limits.append((fig.axes[0].get_xlim(), fig.axes[0].get_ylim()))
        return real_savefig(fig, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    env = gym.make("MCAWaypoint-v0")
    env.reset(seed=0)
    scenario, path = env.unwrapped.scenario, tmp_path / "t.png"
    trajectory = np.array([scenario.start[:2], scenario.waypoints[0][:2]])
    save_trajectory_png(scenario, [trajectory], str(path), extent=((-3.0, 5.0), (-2.0, 6.0)))
    save_trajectory_png(scenario, [trajectory], str(path))
    assert path.stat().st_size > 0
    assert limits[0] == ((-3.0, 5.0), (-2.0, 6.0))
    (x_lo, x_hi), _ = limits[1]  # by default everything: the walls too
    walls = np.array(scenario.walls)
    assert x_lo <= walls[..., 0].min() and x_hi >= walls[..., 0].max()
