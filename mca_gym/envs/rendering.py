"""Drawing: a pygame renderer for the environments and a matplotlib trajectory plot.

Both read world and task state only; neither feeds the observation. pygame and matplotlib are
imported lazily, so building an environment without rendering imports neither.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from mca_gym.simulator.world import ellipse_polygon

if TYPE_CHECKING:
    from mca_gym.scenarios.schema import Scenario

CAMERAS = ("layout", "follow")
"""``layout``: the whole layout, fitted and centred; ``follow``: a fixed-size view centred on vehicle 0."""

_BACKGROUND = (245, 245, 240)
_OBSTACLE = (120, 120, 130)
_INFLUENCE = (190, 150, 150)
_WALL = (40, 40, 40)
_WAYPOINT = (30, 120, 200)
_CURRENT = (220, 120, 20)
_VEHICLE = (200, 40, 40)
_VEHICLE_FILL = (250, 205, 205)
_TRACE = (200, 80, 80)
_RAY = (240, 190, 190)
_TARGET = (40, 150, 60)


def _pixels(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 16 <= value <= 4096:
        raise ValueError(f"RenderConfig.{name} must be an integer in [16, 4096] pixels, got {value!r}")
    return int(value)


def _length(value: Any, name: str, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"RenderConfig.{name} must be a number of metres, got {value!r}")
    if not (math.isfinite(value) and 0.0 <= value <= high):
        raise ValueError(f"RenderConfig.{name} must be in [0, {high:g}] m, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class RenderConfig:
    """What ``render()`` draws: picture size and camera (``render_config=`` of both environments).

    A dict with these keys may be given instead, e.g.
    ``gym.make("MCAWaypoint-v0", render_mode="rgb_array", render_config={"camera": "follow"})``.
    """

    width: int = 720
    """Picture width, in pixels."""
    height: int = 720
    """Picture height, in pixels."""
    camera: str = "layout"
    """``layout`` frames the whole layout (walls, waypoints, obstacles and starts), centred and
    fixed for the episode; ``follow`` keeps vehicle 0 (the leader in formation) at the centre."""
    view: float = 30.0
    """With ``camera="follow"``: the width of the view, in m (its height follows the aspect)."""
    margin: float = 3.0
    """With ``camera="layout"``: room left around the layout, in m."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "width", _pixels(self.width, "width"))
        object.__setattr__(self, "height", _pixels(self.height, "height"))
        if self.camera not in CAMERAS:
            raise ValueError(f"RenderConfig.camera must be one of {list(CAMERAS)}, got {self.camera!r}")
        object.__setattr__(self, "view", _length(self.view, "view", 1000.0))
        if self.view < 1.0:
            raise ValueError(f"RenderConfig.view must be in [1, 1000] m, got {self.view!r}")
        object.__setattr__(self, "margin", _length(self.margin, "margin", 100.0))


def influence_growth(env: Any) -> float:
    """How much the drawn ellipse of influence exceeds its obstacle: R_R plus the safety margin (m)."""
    return env.world.params.radius + getattr(env, "safety_margin", 0.0)


def layout_extent(env: Any) -> tuple[np.ndarray, np.ndarray]:
    """The (lo, hi) corners of what a layout holds now: walls, waypoints, vehicles, obstacles
    with their drawn ellipses of influence."""
    world = env.world
    grow = influence_growth(env)
    pts = [np.asarray(w, dtype=float) for wall in world.walls for w in wall]
    pts += [np.array([v.x, v.y]) for v in world.vehicles]
    task = getattr(env, "task", None)
    if task is not None:
        pts += list(np.asarray(task.targets)[:, :2])
    for (cx, cy), (a, b) in zip(world.obstacle_centers, world.obstacle_axes):
        r = max(a, b) + grow
        pts += [np.array([cx - r, cy - r]), np.array([cx + r, cy + r])]
    extent = np.array(pts)
    return extent.min(axis=0), extent.max(axis=0)


class Camera:
    """World (m) to picture (px) transform: a uniform scale and a centre, y pointing up."""

    def __init__(self, centre: np.ndarray, scale: float, size: tuple[int, int]) -> None:
        self.centre = np.asarray(centre, dtype=float)
        self.scale = float(scale)
        self.size = size

    @classmethod
    def fit(cls, lo: np.ndarray, hi: np.ndarray, size: tuple[int, int], margin: float) -> "Camera":
        """The largest scale that shows the box [lo, hi] grown by ``margin``, centred."""
        span = np.maximum(np.asarray(hi, float) - np.asarray(lo, float) + 2.0 * margin, 1.0)
        return cls((np.asarray(lo, float) + np.asarray(hi, float)) / 2.0, min(size[0] / span[0], size[1] / span[1]), size)

    def px(self, x: float, y: float) -> tuple[int, int]:
        """Pixel (column, row) of the world point (x, y)."""
        w, h = self.size
        return (
            int(round(w / 2.0 + (x - self.centre[0]) * self.scale)),
            int(round(h / 2.0 - (y - self.centre[1]) * self.scale)),
        )


class Renderer:
    """Draws an environment's world and task onto a pygame surface."""

    def __init__(self, mode: str, fps: int, config: RenderConfig | None = None) -> None:
        if mode == "rgb_array":
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        import pygame

        self._pg = pygame
        self.mode = mode
        self.fps = fps
        self.config = config or RenderConfig()
        size = (self.config.width, self.config.height)
        self._layout_world: Any = None  # the World the layout camera was fitted to
        self._layout_camera: Camera | None = None
        if mode == "human":
            pygame.display.init()
            self.screen = pygame.display.set_mode(size)
            self.clock = pygame.time.Clock()
        else:
            self.screen = pygame.Surface(size)
            self.clock = None

    def reset(self) -> None:
        """Called by the environments on reset: the layout camera is fitted again at the next draw."""
        self._layout_world = None

    def camera(self, env: Any) -> Camera:
        """The camera for this frame (see :class:`RenderConfig`)."""
        cfg = self.config
        size = (cfg.width, cfg.height)
        if cfg.camera == "follow":
            v0 = env.world.vehicles[0]
            return Camera(np.array([v0.x, v0.y]), cfg.width / cfg.view, size)
        if self._layout_world is not env.world or self._layout_camera is None:
            lo, hi = layout_extent(env)
            self._layout_camera = Camera.fit(lo, hi, size, cfg.margin)
            self._layout_world = env.world
        return self._layout_camera

    def draw(self, env: Any) -> np.ndarray | None:
        """Draw the current state of a waypoint or formation environment."""
        pg = self._pg
        world = env.world
        vehicles = world.vehicles
        cam = self.camera(env)
        scale, px = cam.scale, cam.px

        surf = self.screen
        surf.fill(_BACKGROUND)
        grow = influence_growth(env)
        for i in range(world.n_obstacles):
            cx, cy = world.obstacle_centers[i]
            a, b = world.obstacle_axes[i]
            ang = world.obstacle_angles[i]
            infl = [px(cx + x, cy + y) for x, y in ellipse_polygon((a + grow, b + grow), ang, 48)]
            pg.draw.polygon(surf, _INFLUENCE, infl, 1)
            body = [px(cx + x, cy + y) for x, y in ellipse_polygon((a, b), ang, 48)]
            pg.draw.polygon(surf, _OBSTACLE, body)
        for (x1, y1), (x2, y2) in world.walls:
            pg.draw.line(surf, _WALL, px(x1, y1), px(x2, y2), 3)
        task = getattr(env, "task", None)
        if task is not None:
            for j, (tx, ty, tth, _) in enumerate(task.targets):
                color = _CURRENT if j == task.index else _WAYPOINT
                r = max(2, int(task.e_dis * scale))
                pg.draw.circle(surf, color, px(tx, ty), r, 1)
                half = 3.0  # the Y_Tj axis, drawn 3 m to each side
                ax, ay = -math.sin(tth) * half, math.cos(tth) * half
                pg.draw.line(surf, color, px(tx - ax, ty - ay), px(tx + ax, ty + ay), 1)
        targets = getattr(env, "virtual_targets", None)  # formation env: (n, >=3) of x_T, y_T, theta_T
        if targets is not None:
            for tx, ty, tth in np.asarray(targets)[:, :3]:
                pg.draw.circle(surf, _TARGET, px(tx, ty), 4, 1)
                pg.draw.line(surf, _TARGET, px(tx, ty), px(tx + 1.5 * math.cos(tth), ty + 1.5 * math.sin(tth)), 1)
        lidar = getattr(env, "last_lidar", None)
        if lidar is not None and hasattr(env, "lidar"):
            v0 = vehicles[0]
            for rel, rng in zip(env.lidar.relative_angles, lidar):
                ang = v0.theta + rel
                pg.draw.line(surf, _RAY, px(v0.x, v0.y), px(v0.x + rng * math.cos(ang), v0.y + rng * math.sin(ang)), 1)
        for trail in world.trails:
            if len(trail) > 1:
                pg.draw.lines(surf, _TRACE, False, [px(x, y) for x, y in trail], 2)
        radius = world.params.radius
        for v in vehicles:
            r = max(3, int(round(radius * scale)))
            pg.draw.circle(surf, _VEHICLE_FILL, px(v.x, v.y), r)
            pg.draw.circle(surf, _VEHICLE, px(v.x, v.y), r, 2)
            nose = (v.x + radius * math.cos(v.theta), v.y + radius * math.sin(v.theta))
            pg.draw.line(surf, _VEHICLE, px(v.x, v.y), px(*nose), 2)
        if self.mode == "human":
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(np.array(pg.surfarray.pixels3d(surf)), (1, 0, 2)).copy()

    def close(self) -> None:
        """Close the window (if any)."""
        if self.mode == "human":
            self._pg.display.quit()


class RenderingMixin:
    """``render()`` and ``close()`` for an environment with ``world``, ``render_mode``, ``metadata``.

    The :class:`Renderer` is built lazily on the first ``render()`` call and kept in
    ``_renderer``; the environment calls ``_renderer.reset()`` on reset if it exists.
    """

    _renderer: "Renderer | None" = None
    render_config: RenderConfig = RenderConfig()

    def __getstate__(self) -> dict[str, Any]:
        """The state to copy or pickle: everything but the renderer (a pygame module and surface).

        The copy builds its own renderer on its first ``render()``, so ``copy.deepcopy``,
        ``pickle`` and ``cloudpickle`` work before and after rendering.
        """
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state

    def render(self):  # type: ignore[no-untyped-def]
        """Draw the world (rgb_array: an (H, W, 3) uint8 array; human: a pygame window)."""
        if self.render_mode is None:  # type: ignore[attr-defined]
            from gymnasium import logger

            logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self.world is None:  # type: ignore[attr-defined]
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            self._renderer = Renderer(self.render_mode, self.metadata["render_fps"], self.render_config)  # type: ignore[attr-defined]
        return self._renderer.draw(self)

    def close(self) -> None:
        """Close the renderer's window (if any)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def save_gif(frames: Sequence[np.ndarray], path: str | os.PathLike[str], fps: float = 10.0) -> None:
    """Write (H, W, 3) uint8 frames as an endlessly looping animated GIF, with Pillow.

    The project's own video writer: it needs no extra (for MP4 through
    ``gymnasium.wrappers.RecordVideo``, install the ``video`` extra). The renderer draws with
    few colours, so each frame maps onto an adaptive 256-colour palette without visible loss.
    """
    from PIL import Image

    if len(frames) == 0:
        raise ValueError("save_gif needs at least one frame")
    if not (math.isfinite(fps) and 0.0 < fps <= 100.0):
        raise ValueError(f"save_gif fps must be in (0, 100], got {fps!r}")
    images = []
    for k, frame in enumerate(frames):
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"save_gif frame {k} must be an (H, W, 3) uint8 array, got {frame.dtype} {frame.shape}")
        images.append(Image.fromarray(frame).quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE))
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=int(round(1000.0 / fps)), loop=0, optimize=False
    )


def save_trajectory_png(
    scenario: "Scenario",
    trajectories: Sequence[np.ndarray],
    path: str,
    labels: Sequence[str] | None = None,
    vehicle_radius: float | None = None,
    title: str | None = None,
    extent: tuple[tuple[float, float], tuple[float, float]] | None = None,
) -> None:
    """Plot a scenario and one or more (N, 2+) trajectories of (x, y, ...) to a PNG file.

    Draws obstacles, walls, waypoints with their E_dis circles and Y axes, and each trajectory;
    ``extent`` ((x_lo, x_hi), (y_lo, y_hi)) in m frames a part of it (default: everything).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Ellipse

    from mca_gym.tasks.waypoint import waypoint_headings

    fig, ax = plt.subplots(figsize=(7, 7))
    for ob in scenario.obstacles:
        ax.add_patch(Ellipse(ob.center, 2 * ob.axes[0], 2 * ob.axes[1], angle=math.degrees(ob.angle), color="0.55"))
        if vehicle_radius is not None:
            ax.add_patch(
                Ellipse(
                    ob.center,
                    2 * (ob.axes[0] + vehicle_radius),
                    2 * (ob.axes[1] + vehicle_radius),
                    angle=math.degrees(ob.angle),
                    fill=False,
                    ls=":",
                    color="0.4",
                )
            )
    for (x1, y1), (x2, y2) in scenario.walls:
        ax.plot([x1, x2], [y1, y2], color="k", lw=2)
    wps = np.array(scenario.waypoints)
    headings = waypoint_headings(scenario.start[:2], wps[:, :2])
    for (x, y, _), th in zip(wps, headings):
        ax.add_patch(Circle((x, y), scenario.e_dis, fill=False, color="tab:blue"))
        ax.plot([x + 3 * math.sin(th), x - 3 * math.sin(th)], [y - 3 * math.cos(th), y + 3 * math.cos(th)], color="tab:blue", lw=0.8)
    ax.plot(wps[:, 0], wps[:, 1], "o", color="tab:blue", ms=4, label="waypoints")
    ax.plot(*scenario.start[:2], "s", color="k", ms=6, label="start")
    for k, traj in enumerate(trajectories):
        traj = np.asarray(traj)
        ax.plot(traj[:, 0], traj[:, 1], lw=1.6, label=None if labels is None else labels[k])
    if extent is not None:
        ax.set_xlim(*extent[0])
        ax.set_ylim(*extent[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
