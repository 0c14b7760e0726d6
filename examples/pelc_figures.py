"""Fig. 5-like PELC shapes and a Fig. 4-like global plan by PELC sequences, as PNGs under docs/.

    python examples/pelc_figures.py [--out docs]

- ``pelc_shapes.png``: trajectories of the PELC field (baselines.mca_analytic.pelc) round the
  ellipse a = 2, b = 1, for three values of mu (columns) and two offsets (rows), r = +1, from
  points outside and inside the parallel curve (dashed), which they all converge to.
- ``planning.png``: the planner (baselines.mca_analytic.planner) on a hand-built scene where
  walls close some sides (top) and on the validation layout 1,000,009 of MCAWaypoint-v0 (bottom):
  every simulated candidate (dotted where valid, "+" where it collided or left the arena), the
  chosen sequence (solid, arrows, numbered in the order of its decisions).
"""

from __future__ import annotations

import argparse
import math
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Ellipse

from baselines.mca_analytic.pelc import parallel_curve, pelc_field
from baselines.mca_analytic.planner import PlannedPath, plan_path
from mca_gym.scenarios.generator import generate_scenario

SHAPE_ELLIPSE = (0.0, 0.0, 2.0, 1.0, 0.0)

HAND_START = (0.0, 0.0, 0.0)
HAND_WAYPOINTS = [(24.0, 4.0, 1.5), (48.0, 0.0, 1.5), (60.0, 10.0, 0.0)]
HAND_OBSTACLES = [
    (9.0, 0.8, 2.0, 1.2, 0.4), (17.0, 3.0, 1.2, 0.8, 1.0), (24.0, -4.0, 1.5, 1.0, 0.0),
    (35.0, 2.5, 2.2, 1.0, -0.5), (53.0, 3.5, 1.5, 1.0, 0.8),
]
HAND_WALLS = [((5.0, 4.6), (14.0, 4.6)), ((30.0, -1.2), (40.0, -1.2)), ((-4.0, -9.0), (64.0, -9.0)), ((-4.0, 15.0), (64.0, 15.0))]

PLAN_SEED = 1_000_009


def _streamline(start: tuple[float, float], offset: float, mu: float, arc: float = 30.0, h: float = 0.05) -> np.ndarray:
    """RK4 in arc length on the unit PELC field (r = +1)."""

    def unit(x: float, y: float) -> tuple[float, float]:
        fx, fy = pelc_field(x, y, SHAPE_ELLIPSE, offset, 1, mu)
        n = math.hypot(fx, fy)
        return fx / n, fy / n

    pts = [start]
    x, y = start
    for _ in range(int(arc / h)):
        k1 = unit(x, y)
        k2 = unit(x + 0.5 * h * k1[0], y + 0.5 * h * k1[1])
        k3 = unit(x + 0.5 * h * k2[0], y + 0.5 * h * k2[1])
        k4 = unit(x + h * k3[0], y + h * k3[1])
        x += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        y += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        pts.append((x, y))
    return np.array(pts)


def _draw_ellipse(ax, e, **kw) -> None:
    h, k, a, b, om = e
    ax.add_patch(Ellipse((h, k), 2 * a, 2 * b, angle=math.degrees(om), **kw))


def pelc_shapes(path: str, mus=(0.05, 0.2, 1.0), offsets=(0.6, 1.8)) -> None:
    """Fig. 5-like: PELC trajectories for several mu and offsets."""
    fig, axes = plt.subplots(len(offsets), len(mus), figsize=(4.2 * len(mus), 3.6 * len(offsets)))
    starts = [(6.5 * math.cos(t), 5.0 * math.sin(t)) for t in np.linspace(0, 2 * math.pi, 8, endpoint=False)]
    starts += [(2.3, 0.2), (-0.5, 1.2)]
    for row, offset in zip(axes, offsets):
        for ax, mu in zip(row, mus):
            for start in starts:
                pts = _streamline(start, offset, mu)
                ax.plot(pts[:, 0], pts[:, 1], lw=0.9)
                ax.plot(*start, "k.", ms=4)
            curve = parallel_curve(SHAPE_ELLIPSE, offset)
            ax.plot(np.r_[curve[:, 0], curve[0, 0]], np.r_[curve[:, 1], curve[0, 1]], "k--", lw=1.2)
            _draw_ellipse(ax, SHAPE_ELLIPSE, color="0.6")
            ax.set_title(f"PELC, offset {offset} m, mu = {mu}", fontsize=10)
            ax.set_aspect("equal")
            ax.set_xlim(-7, 7)
            ax.set_ylim(-5.5, 5.5)
    fig.suptitle("Parallel elliptic limit cycles (r = +1, clockwise) round the ellipse a = 2 m, b = 1 m; dashed: the parallel curve")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _draw_plan(ax, plan: PlannedPath, start, waypoints, obstacles, walls, title: str) -> None:
    for e in obstacles:
        _draw_ellipse(ax, e, color="0.6")
    for p, q in walls:
        ax.plot([p[0], q[0]], [p[1], q[1]], "k-", lw=2.5)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ax.plot(plan.x, plan.y, "-", lw=2.5, color="0.25")
    for i, c in enumerate(plan.candidates):
        if c.valid:
            ax.plot(c.x, c.y, ":", lw=1.5, color=colors[i % len(colors)])
        else:
            ax.plot(c.x[::3], c.y[::3], "+", ms=5, color="tab:red")
    step = max(len(plan.x) // 12, 1)
    for i in range(0, len(plan.x) - 1, step):
        ax.annotate("", (plan.x[i + 1], plan.y[i + 1]), (plan.x[i], plan.y[i]), arrowprops={"arrowstyle": "-|>", "color": "0.25"})
    for n, choice in enumerate(plan.sequence, 1):
        h, k = obstacles[choice.obstacle][:2]
        ax.text(h, k, str(n), ha="center", va="center", fontsize=11, weight="bold", color="white")
    wp = np.array([w[:2] for w in waypoints])
    ax.plot(wp[:, 0], wp[:, 1], "o", color="tab:blue", ms=7)
    ax.plot(start[0], start[1], "s", color="tab:green", ms=7)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)


def planning(path: str) -> None:
    """Fig. 4-like: candidates, invalid ones marked, the chosen sequence."""
    fig, axes = plt.subplots(2, 1, figsize=(11, 11))
    plan = plan_path(HAND_START, HAND_WAYPOINTS, HAND_OBSTACLES, HAND_WALLS)
    n_bad = sum(not c.valid for c in plan.candidates)
    _draw_plan(
        axes[0], plan, HAND_START, HAND_WAYPOINTS, HAND_OBSTACLES, HAND_WALLS,
        f"hand-built scene: {len(plan.candidates)} candidates, {n_bad} invalid (+), cost {plan.cost:.1f} m",
    )
    scenario = generate_scenario(PLAN_SEED, "cluttered")
    obstacles = [(o.center[0], o.center[1], o.axes[0], o.axes[1], o.angle) for o in scenario.obstacles]
    plan = plan_path(scenario.start, scenario.waypoints, obstacles, scenario.walls)
    n_bad = sum(not c.valid for c in plan.candidates)
    _draw_plan(
        axes[1], plan, scenario.start, scenario.waypoints, obstacles, scenario.walls,
        f"MCAWaypoint-v0 validation layout {PLAN_SEED}: {len(plan.candidates)} candidates, {n_bad} invalid, cost {plan.cost:.1f} m",
    )
    fig.suptitle("Global planning by PELC sequences (Fig. 4)\ndotted: valid candidates; +: invalid ones; solid: the chosen sequence (numbers: its decisions)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="docs", help="folder for the PNGs")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    pelc_shapes(os.path.join(args.out, "pelc_shapes.png"))
    planning(os.path.join(args.out, "planning.png"))
    print(f"wrote pelc_shapes.png and planning.png to {args.out}")


if __name__ == "__main__":
    main()
