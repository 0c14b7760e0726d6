"""Training-only variants of a layout: episodes that start on the final leg.

The final target ends the task only when the vehicle comes within E_dis of it (sec. II-A),
while Algorithm 1 leaves every other waypoint as soon as the vehicle crosses its Y axis,
anywhere along it. So the one manoeuvre that needs close-range pursuit of a point comes once
per episode, after N - 1 legs that never train it. A *final-leg start* makes it frequent: the
vehicle starts, at rest, on the second-to-last waypoint T_{N-1}, and T_N is its only waypoint.

Its heading blends the direction of the leg that arrives at T_{N-1} (what a vehicle carries
when Algorithm 1 switches there) with theta_{T_{N-1}} (eq. 14, toward T_N): the start covers
the headings a vehicle has at that switch. The obstacles, walls and tolerances are the layout's;
the generator keeps every waypoint at least ``WAYPOINT_CLEARANCE`` from the obstacles, so the
start is free. The time limit is the generator's rule applied to the one leg.

The environments draw these starts with ``final_leg_starts=p`` (the probability per reset); the
leaderboard and the validation runs never set it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mca_gym.scenarios.generator import AVERAGE_SPEED_FOR_LIMIT
from mca_gym.scenarios.schema import Scenario
from mca_gym.simulator.geometry import wrap_angle

FINAL_LEG_SUFFIX = "-final-leg"
"""Appended to the layout's name."""


def final_leg_scenario(scenario: Scenario, blend: float) -> Scenario:
    """The final leg of ``scenario`` as its own episode (see the module docstring).

    ``blend`` in [0, 1] picks the start heading: 0 is the direction of the leg arriving at
    T_{N-1}, 1 is theta_{T_{N-1}} of eq. 14, in between the linear blend of the two angles along
    the shorter arc. A layout with a single waypoint is returned as it is.
    """
    blend = float(blend)
    if not 0.0 <= blend <= 1.0:
        raise ValueError(f"blend must be in [0, 1], got {blend!r}")
    wp = scenario.waypoints
    if len(wp) < 2:
        return scenario
    px, py = scenario.start[:2] if len(wp) == 2 else wp[-3][:2]
    (x1, y1), (x2, y2) = wp[-2][:2], wp[-1][:2]
    incoming = math.atan2(y1 - py, x1 - px)
    outgoing = math.atan2(y2 - y1, x2 - x1)
    heading = wrap_angle(incoming + blend * wrap_angle(outgoing - incoming))
    leg = math.hypot(x2 - x1, y2 - y1)
    return dataclasses.replace(
        scenario,
        start=(float(x1), float(y1), float(heading)),
        waypoints=(wp[-1],),
        time_limit=round(leg / AVERAGE_SPEED_FOR_LIMIT + 20.0, 1),
        name=scenario.name + FINAL_LEG_SUFFIX,
    )


def draw_final_leg_blend(rng: np.random.Generator, final_leg_starts: float) -> float | None:
    """The heading blend of a final-leg start, or None for a whole layout, drawn from ``rng``.

    Both MCAWaypoint front ends draw through here, after the layout and from the episode's own
    generator, so that they start the same episodes on the final leg. Nothing is drawn at p = 0.
    """
    if final_leg_starts and rng.random() < final_leg_starts:
        return float(rng.random())
    return None


def check_final_leg_starts(value: object) -> float:
    """``final_leg_starts`` as a float probability; ValueError naming the field otherwise."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and 0.0 <= float(value) <= 1.0
    if not ok:
        raise ValueError(f"final_leg_starts must be a probability in [0, 1], got {value!r}")
    return float(value)
