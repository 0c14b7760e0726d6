"""baselines.rl.diagnose: the collision profile of a trace, worked by hand, and the played report."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.rl.diagnose import below_full_share, collision_profile, diagnose, main, outcome
from mca_gym.evaluation.recording import EpisodeTrace

SPEED_COMMANDS = [1.0] * 10 + [0.5, 1.0, 1.2, -0.5, 1.0, 1.0, 0.995, 0.2, 1.0, 1.0]


def _trace(commands=SPEED_COMMANDS, contact_steps=(17, 18), success=False) -> EpisodeTrace:
    n = len(commands)
    rows = np.zeros(n + 1)
    speed = np.linspace(0.0, 2.0, n + 1)
    collision = np.zeros(n, dtype=bool)
    collision[list(contact_steps)] = True
    return EpisodeTrace(
        time=0.1 * np.arange(n + 1), x=rows, y=rows, theta=rows, speed=speed, steering=rows,
        target=np.zeros((n + 1, 4)), clearance=np.ones(n + 1), waypoint_index=np.zeros(n + 1, dtype=int),
        action=np.column_stack([commands, np.zeros(n)]), reward=np.zeros(n), cost=np.zeros(n),
        collision=collision, success=success, terminated=bool(contact_steps or success),
    )


def test_collision_profile_by_hand():
    profile = collision_profile(_trace(), window=5)
    # steps 13..17: -0.5, 1.0, 1.0, 0.995, 0.2 -> mean 2.695 / 5; three at >= 0.99
    assert profile["step"] == 17
    assert profile["speed_mps"] == pytest.approx(17 * 2.0 / 20)
    assert profile["mean_command"] == pytest.approx(0.539)
    assert profile["full_share"] == pytest.approx(0.6)


def test_collision_profile_window_shortened_at_the_start_and_none_without_contact():
    profile = collision_profile(_trace(contact_steps=(2,)), window=15)
    assert profile["step"] == 2 and profile["mean_command"] == pytest.approx(1.0) and profile["full_share"] == 1.0
    assert collision_profile(_trace(contact_steps=())) is None


def test_below_full_share_and_outcome_by_hand():
    # below 0.99 after clipping: 0.5, -0.5, 0.2 (1.2 clips to 1.0) -> 3 of 20
    assert below_full_share([_trace()]) == pytest.approx(0.15)
    assert below_full_share([_trace(), _trace(commands=[0.0] * 20)]) == pytest.approx(23 / 40)
    assert outcome(_trace()) == "collision"
    assert outcome(_trace(contact_steps=(), success=True)) == "success"
    assert outcome(_trace(contact_steps=())) == "timeout"


@pytest.mark.parametrize("window", [0, -3, 2.5, True])
def test_bad_window_is_one_clear_error(window):
    with pytest.raises(ValueError, match="window must be a positive integer"):
        collision_profile(_trace(), window=window)


def test_formation_env_is_refused():
    with pytest.raises(ValueError, match="env must be an MCAWaypoint id"):
        diagnose("formation_v0", "mca", [1000000])


def test_reference_report_on_one_validation_layout():
    report = diagnose("MCAWaypoint-v0", "mca", [1000000], window=10)
    assert report["outcomes"] == {"success": 1, "collision": 0, "timeout": 0}
    assert report["collisions"] == [] and report["action_std"] is None
    assert 0.0 < report["below_full_share"] < 1.0  # the MCA brakes into each waypoint


def test_shipped_ppo_navigation_seed_1_hits_at_full_speed(tmp_path):
    """The README's finding: the from-scratch PPO drives into the obstacle with the command at +1."""
    spec = "sb3:ppo:baselines/rl/checkpoints/MCAWaypoint-v0__ppo-navigation__s1/model.zip"
    report = diagnose("MCAWaypoint-v0", spec, [1000031])
    assert report["outcomes"]["collision"] == 1
    (hit,) = report["collisions"]
    assert hit["speed_mps"] == pytest.approx(2.0, abs=0.01) and hit["full_share"] == 1.0
    assert len(report["action_std"]) == 2 and min(report["action_std"]) > 1.0  # the unbounded std grew past 1
    out = tmp_path / "report.json"
    assert main(["--policy", "mca", "--episodes", "1", "--out", str(out)]) == 0
    assert '"success": 1' in out.read_text()
