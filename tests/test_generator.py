"""Seeded layouts: determinism, feasibility, disjoint suites and the pinned test suite."""

import itertools
import math

import numpy as np
import pytest

from mca_gym.scenarios.generator import (
    DIFFICULTIES,
    PASS_GAP,
    SUITES,
    WAYPOINT_CLEARANCE,
    generate_scenario,
    layouts_hash,
    suite_seeds,
)
from mca_gym.scenarios.schema import check_start_clear, parse_scenario
from mca_gym.simulator.vehicle import VehicleParams

# The published test suite never changes: these hashes pin its generated layouts.
PINNED_TEST_LAYOUTS = {
    "open": "a62c2c400db3e85262571b891009d6846be865e4f515b281840c82a2bec35716",
    "cluttered": "7ea867c26e1c584dde70c5ce974617cf9cf1f3ebfe3d2700466f3b0d04ac7bd6",
    "corridor": "77699e64cd1700ccfc4bdaa212ce0b1e372ec90f2cf8d12d2db4f9da1c403ba3",
    "dynamic": "e867209859ec367a8b60a3489109b9f842778bef3a1c49140f6a9db85aaa986e",
    "dense": "49a602c0594bcd6661d8df2ef46435a216c0ba9909d3f476adfc4328e961a636",
}


@pytest.mark.parametrize("difficulty", DIFFICULTIES)
def test_test_suite_layouts_are_pinned(difficulty):
    assert layouts_hash(suite_seeds("test"), difficulty) == PINNED_TEST_LAYOUTS[difficulty]


def test_suites_are_disjoint_and_sized():
    sets = {name: set(r) for name, r in SUITES.items()}
    for a, b in itertools.combinations(sets, 2):
        assert not sets[a] & sets[b]
    assert len(sets["test"]) == 100 and len(sets["validation"]) == 200
    with pytest.raises(ValueError, match="unknown seed suite"):
        suite_seeds("holdout")
    with pytest.raises(ValueError, match="unknown difficulty"):
        generate_scenario(0, "hard")


def test_same_seed_same_layout_and_different_seeds_differ():
    assert generate_scenario(7, "cluttered") == generate_scenario(7, "cluttered")
    assert generate_scenario(7, "cluttered") != generate_scenario(8, "cluttered")


@pytest.mark.parametrize("difficulty", [d for d in DIFFICULTIES if d != "dense"])  # dense: tests/test_dense.py
def test_layouts_are_feasible(difficulty):
    p = VehicleParams()
    for seed in list(range(40)) + suite_seeds("test")[:40]:
        sc = generate_scenario(seed, difficulty)
        parse_scenario(sc.to_dict(), vehicle_radius=p.radius)  # passes the schema's own checks
        check_start_clear(sc, p.radius)
        anchors = np.array([sc.start[:2]] + [w[:2] for w in sc.waypoints])
        legs = np.diff(anchors, axis=0)
        assert np.all(np.hypot(*legs.T) >= 12.0)
        turns = np.diff(np.arctan2(legs[:, 1], legs[:, 0]))
        assert np.all(np.abs((turns + math.pi) % (2 * math.pi) - math.pi) <= math.pi / 3 + 1e-9)
        static = [o for o in sc.obstacles if not o.moving]
        for o in sc.obstacles:
            gaps = np.hypot(*(anchors - o.center).T) - max(o.axes)
            assert np.all(gaps >= WAYPOINT_CLEARANCE - 1e-9)
        for o1, o2 in itertools.combinations(static, 2):
            gap = math.dist(o1.center, o2.center) - max(o1.axes) - max(o2.axes)
            assert gap >= PASS_GAP - 1e-9 > 2 * p.radius
        assert sc.waypoints[-1][2] == 0.0 and all(w[2] > 0 for w in sc.waypoints[:-1])


def test_difficulties_have_what_they_say():
    scs = {d: [generate_scenario(s, d) for s in range(20)] for d in DIFFICULTIES}
    assert all(not sc.obstacles for sc in scs["open"])
    assert all(sc.obstacles and not any(o.moving for o in sc.obstacles) for sc in scs["cluttered"])
    assert all(any(o.moving for o in sc.obstacles) for sc in scs["dynamic"])
    assert all(len(sc.walls) > 4 for sc in scs["corridor"])
