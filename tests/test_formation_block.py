"""Tests of mca_gym.tasks.virtual_targets: virtual targets (eq. 15-19) and reconfiguration (eq. 20-21)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mca_gym.tasks.virtual_targets import (
    FORMATIONS,
    FormationSchedule,
    formation_nodes,
    node_heading_offset,
    node_heading_rate,
    reconfigure,
    virtual_target,
    virtual_target_from_curvature,
)
from mca_gym.simulator.geometry import wrap_angle

# ---------------------------------------------------------------------------------------------
# eq. 15-19, values worked out by hand


def test_node_position_by_hand() -> None:
    # Leader at (1, 2) heading +y: h = -5 behind is y - 5, l = 4 to the left is x - 4.
    target = virtual_target((1.0, 2.0, math.pi / 2), 1.0, 0.0, math.inf, 0.0, -5.0, 4.0)
    assert target.x == pytest.approx(-3.0, abs=1e-12)
    assert target.y == pytest.approx(-3.0, abs=1e-12)
    assert target.theta == pytest.approx(math.pi / 2, abs=1e-12)
    assert target.v == pytest.approx(1.0)
    assert target.omega == 0.0


@pytest.mark.parametrize("r_cL", [math.inf, -math.inf])
def test_straight_line_gives_zero_beta_and_beta_dot(r_cL: float) -> None:
    # A non-zero r_cL_dot at an infinite radius means no change of curvature.
    target = virtual_target((0.0, 0.0, 0.3), 2.0, 0.0, r_cL, 3.0, -5.0, -4.0)
    assert target.theta == pytest.approx(0.3, abs=1e-15)
    assert target.omega == 0.0
    assert target.v == pytest.approx(2.0)


def test_zero_curvature_form_gives_zero_beta() -> None:
    target = virtual_target_from_curvature((0.0, 0.0, -1.0), 1.0, 0.0, 0.0, 0.0, -5.0, 4.0)
    assert target.theta == pytest.approx(-1.0, abs=1e-15)
    assert target.omega == 0.0


def test_speed_eq17_by_hand() -> None:
    # v_L = 2, omega_L = 0.2 (r = 10), node (-5, 4): (2 - 0.8, -1) -> sqrt(2.44).
    target = virtual_target((0.0, 0.0, 0.0), 2.0, 0.2, 10.0, 0.0, -5.0, 4.0)
    assert target.v == pytest.approx(math.sqrt(2.44), rel=1e-12)
    # Constant radius: omega_T = omega_L (the paper's remark after eq. 19).
    assert target.omega == pytest.approx(0.2, rel=1e-12)


def test_beta_dot_eq19_by_hand_in_both_forms() -> None:
    # h = -5, l = 4, r = 10, r_dot = 2: eq. 19 gives -(-5)(2) / (6^2 + 5^2) = 10 / 61.
    omega_L = 0.1
    by_radius = virtual_target((0.0, 0.0, 0.0), 1.0, omega_L, 10.0, 2.0, -5.0, 4.0)
    by_curvature = virtual_target_from_curvature(
        (0.0, 0.0, 0.0), 1.0, omega_L, 0.1, -2.0 / 100.0, -5.0, 4.0
    )
    assert by_radius.omega == pytest.approx(omega_L + 10.0 / 61.0, rel=1e-12)
    assert by_curvature.omega == pytest.approx(omega_L + 10.0 / 61.0, rel=1e-12)


@pytest.mark.parametrize("r_cL", [30.0, 10.0, 5.0, -3.0, -50.0])
def test_beta_equals_paper_arctan_on_the_leaders_side_of_the_centre(r_cL: float) -> None:
    h, l = -5.0, 4.0  # 1 - l / r > 0 for all these radii
    assert node_heading_offset(h, l, 1.0 / r_cL) == pytest.approx(math.atan(h / (r_cL - l)), abs=1e-14)


def test_beta_is_continuous_where_the_paper_arctan_jumps() -> None:
    h, l, eps = -5.0, 4.0, 1e-6
    below = node_heading_offset(h, l, 1.0 / (l - eps))
    at = node_heading_offset(h, l, 1.0 / l)
    above = node_heading_offset(h, l, 1.0 / (l + eps))
    assert at == pytest.approx(-math.pi / 2, abs=1e-12)  # node abeam the centre: moves sideways
    assert abs(below - above) < 1e-5
    # The principal arctan of eq. 16 jumps by pi at r_cL = l.
    jump = math.atan(h / (l - eps - l)) - math.atan(h / (l + eps - l))
    assert abs(jump) == pytest.approx(math.pi, abs=1e-5)


def test_beta_is_continuous_over_all_curvatures_and_vanishes_on_straights() -> None:
    h, l = -5.0, 4.0
    curvatures = np.linspace(-2.0, 2.0, 40001)
    betas = np.array([node_heading_offset(h, l, c) for c in curvatures])
    assert np.max(np.abs(np.diff(betas))) < 1e-2
    for r_cL in (1e6, -1e6):
        assert node_heading_offset(h, l, 1.0 / r_cL) == pytest.approx(h / r_cL, rel=1e-5)


def test_guard_for_a_node_abreast_of_the_leader() -> None:
    # h = 0: the formula would be 0/0 with the node on the centre of curvature (l c = 1).
    h, l = 0.0, 4.0
    assert node_heading_offset(h, l, 0.25) == 0.0
    assert node_heading_rate(h, l, 0.25, 1.0) == 0.0
    assert node_heading_offset(h, l, 0.3) == pytest.approx(math.pi)  # beyond the centre
    assert node_heading_offset(h, l, 0.2) == 0.0
    at_centre = virtual_target_from_curvature((0.0, 0.0, 0.0), 1.0, 0.25, 0.25, 1.0, h, l)
    assert at_centre.v == pytest.approx(0.0, abs=1e-15)
    assert math.isfinite(at_centre.omega) and at_centre.omega == pytest.approx(0.25)


def test_reversing_leader_gives_negative_speed() -> None:
    target = virtual_target_from_curvature((0.0, 0.0, 0.0), -1.0, 0.0, 0.0, 0.0, -5.0, 4.0)
    assert target.v == pytest.approx(-1.0)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"r_cL": 0.0},
        {"r_cL": math.nan},
        {"r_cL_dot": math.inf},
        {"h": math.nan},
        {"v_L": math.inf},
    ],
)
def test_invalid_inputs_are_rejected(kwargs: dict) -> None:
    args = {"leader_pose": (0.0, 0.0, 0.0), "v_L": 1.0, "omega_L": 0.1, "r_cL": 10.0,
            "r_cL_dot": 0.0, "h": -5.0, "l": 4.0}
    args.update(kwargs)
    with pytest.raises(ValueError):
        virtual_target(**args)


def test_leader_pose_must_have_three_entries() -> None:
    with pytest.raises(ValueError, match="leader_pose"):
        virtual_target_from_curvature((0.0, 0.0), 1.0, 0.0, 0.0, 0.0, -5.0, 4.0)


# ---------------------------------------------------------------------------------------------
# eq. 17-18 against finite differences of eq. 15 along a simulated leader


def _constant(value: float):
    return lambda t: value, lambda t: 0.0


MOTIONS = {
    # name: (speed v(t), curvature c(t), c_dot(t))
    "straight": (lambda t: 1.5, *_constant(0.0)),
    "left_turn": (lambda t: 1.0, *_constant(0.2)),
    "right_turn": (lambda t: 1.2, *_constant(-0.1)),
    # S-curve: curvature crosses zero (r_cL through +-inf), speed changing too.
    "changing_radius": (
        lambda t: 1.0 + 0.3 * math.sin(0.7 * t),
        lambda t: 0.15 * math.sin(0.5 * t),
        lambda t: 0.075 * math.cos(0.5 * t),
    ),
}

# Triangle, line, a node beyond the centre of a 5 m left turn (l c = 1.6) and one ahead.
NODES = [(-5.0, 4.0), (-5.0, -4.0), (-10.0, 0.0), (-3.0, 8.0), (2.0, -1.0)]


def _simulate_leader(speed, curvature, t_end: float = 20.0):
    def rhs(t, state):
        v = speed(t)
        return [v * math.cos(state[2]), v * math.sin(state[2]), v * curvature(t)]

    solution = solve_ivp(rhs, (0.0, t_end), [1.0, -2.0, 0.4], method="DOP853",
                         rtol=1e-12, atol=1e-12, dense_output=True)
    assert solution.success
    return solution.sol


@pytest.mark.parametrize("motion", sorted(MOTIONS))
@pytest.mark.parametrize("node", NODES)
def test_eq17_18_match_finite_differences_of_eq15(motion: str, node: tuple[float, float]) -> None:
    speed, curvature, curvature_rate = MOTIONS[motion]
    leader = _simulate_leader(speed, curvature)
    h, l = node
    delta = 1e-4

    def target(t: float):
        v, c = speed(t), curvature(t)
        return virtual_target_from_curvature(leader(t), v, v * c, c, curvature_rate(t), h, l)

    for t in np.linspace(1.0, 19.0, 13):
        now, before, after = target(t), target(t - delta), target(t + delta)
        vx = (after.x - before.x) / (2 * delta)
        vy = (after.y - before.y) / (2 * delta)
        assert now.v == pytest.approx(math.hypot(vx, vy), rel=1e-6, abs=1e-7)  # eq. 17
        assert abs(wrap_angle(math.atan2(vy, vx) - now.theta)) < 1e-6  # heading = path tangent
        theta_rate = wrap_angle(after.theta - before.theta) / (2 * delta)
        assert now.omega == pytest.approx(theta_rate, rel=1e-6, abs=1e-7)  # eq. 18-19


def test_radius_form_agrees_with_curvature_form_on_a_changing_radius() -> None:
    speed, curvature, curvature_rate = MOTIONS["changing_radius"]
    leader = _simulate_leader(speed, curvature)
    for t in np.linspace(0.5, 19.5, 20):
        v, c, c_dot = speed(t), curvature(t), curvature_rate(t)
        if abs(c) < 1e-3:
            continue
        by_c = virtual_target_from_curvature(leader(t), v, v * c, c, c_dot, -5.0, 4.0)
        by_r = virtual_target(leader(t), v, v * c, 1.0 / c, -c_dot / c**2, -5.0, 4.0)
        assert np.allclose(by_r, by_c, rtol=1e-9, atol=1e-12)


def test_curvature_form_is_finite_where_the_curvature_crosses_zero() -> None:
    # At c = 0 eq. 19 in r form is inf * 0; in curvature form beta_dot = h c_dot.
    target = virtual_target_from_curvature((0.0, 0.0, 0.0), 1.0, 0.0, 0.0, 0.075, -5.0, 4.0)
    assert target.omega == pytest.approx(-5.0 * 0.075, rel=1e-12)


def test_eq17_misses_the_node_motion_during_a_reconfiguration() -> None:
    # Leader on a constant left turn; the nodes switch from triangle to line at t = 2 s.
    v_L, c_L = 1.0, 0.1
    leader = _simulate_leader(lambda t: v_L, lambda t: c_L, t_end=10.0)
    schedule = FormationSchedule("triangle", k_r=0.5)
    schedule.switch_to("line", 2.0)
    delta = 1e-5

    def position(t: float, i: int) -> np.ndarray:
        h, l = schedule.nodes(t)[i]
        target = virtual_target_from_curvature(leader(t), v_L, v_L * c_L, c_L, 0.0, h, l)
        return np.array([target.x, target.y])

    t = 2.5
    omega_L = v_L * c_L
    for i in range(2):
        h, l = schedule.nodes(t)[i]
        h_dot, l_dot = schedule.rates(t)[i]
        measured = np.linalg.norm(position(t + delta, i) - position(t - delta, i)) / (2 * delta)
        eq17 = virtual_target_from_curvature(leader(t), v_L, omega_L, c_L, 0.0, h, l).v
        corrected = math.hypot(v_L - l * omega_L + h_dot, h * omega_L + l_dot)
        assert measured == pytest.approx(corrected, rel=1e-6)
        assert abs(measured - eq17) > 0.1


# ---------------------------------------------------------------------------------------------
# Named formations


@pytest.mark.parametrize("name", sorted(FORMATIONS))
def test_formation_nodes_reproduce_the_table(name: str) -> None:
    assert np.array_equal(formation_nodes(name, 2), np.array(FORMATIONS[name]))


def test_formation_nodes_for_more_followers_by_hand() -> None:
    assert formation_nodes("triangle", 5).tolist() == [
        [-5.0, 4.0], [-5.0, -4.0], [-10.0, 8.0], [-10.0, -8.0], [-15.0, 12.0]]
    assert formation_nodes("line", 3).tolist() == [[-5.0, 0.0], [-10.0, 0.0], [-15.0, 0.0]]
    assert formation_nodes("abreast", 3).tolist() == [[0.0, 4.0], [0.0, -4.0], [0.0, 8.0]]
    assert formation_nodes("triangle", 2, spacing=2.0).tolist() == [[-2.0, 2.0], [-2.0, -2.0]]
    assert formation_nodes("line", 1, spacing=(3.0, 1.0)).tolist() == [[-3.0, 0.0]]


def test_formation_nodes_reject_bad_arguments() -> None:
    with pytest.raises(ValueError, match="'diamond'"):
        formation_nodes("diamond", 2)
    for n in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="n_followers"):
            formation_nodes("line", n)  # type: ignore[arg-type]
    for spacing in (0.0, -1.0, math.nan, (5.0, 0.0), (1.0, 2.0, 3.0)):
        with pytest.raises(ValueError, match="spacing"):
            formation_nodes("line", 2, spacing=spacing)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# Reconfiguration (eq. 20-21)


def test_reconfigure_behind_matches_eq21_by_hand() -> None:
    # Triangle -> line for the right follower: e_f = (-5, 4); k_r (t - t_r) = 1.
    h, l = reconfigure((-5.0, -4.0), (-10.0, 0.0), t=5.0, t_r=3.0, k_r=0.5)
    assert h == pytest.approx(-10.0 + 5.0 * math.exp(-1.0), rel=1e-14)  # eq. 21, e_h < 0
    assert l == pytest.approx(-4.0 * math.exp(-1.0), rel=1e-14)  # smooth, not a jump to l^n


def test_reconfigure_ahead_reaches_the_new_node() -> None:
    # e_h >= 0: read literally eq. 21 would keep (h^f, l^f) forever.
    former, new = (-10.0, 0.0), (-5.0, 4.0)
    h, l = reconfigure(former, new, t=2.0, t_r=0.0, k_r=0.5)
    assert (h, l) == pytest.approx((-5.0 - 5.0 * math.exp(-1.0), 4.0 - 4.0 * math.exp(-1.0)))
    assert reconfigure(former, new, t=200.0, t_r=0.0, k_r=0.5) == pytest.approx(new, abs=1e-12)


@pytest.mark.parametrize("new", [(-10.0, 0.0), (-5.0, 4.0), (0.0, -4.0), (-5.0, -4.0)])
def test_reconfigure_is_continuous_exponential_and_straight(new: tuple[float, float]) -> None:
    former, t_r, k_r = (-5.0, -4.0), 1.5, 0.8
    assert reconfigure(former, new, t_r, t_r, k_r) == former  # exactly the former node
    assert reconfigure(former, new, t_r - 3.0, t_r, k_r) == former
    assert reconfigure(former, new, t_r + 1e-9, t_r, k_r) == pytest.approx(former, abs=1e-8)
    error = np.subtract(new, former)
    for tau in (0.3, 1.0, 4.0):
        now = np.subtract(new, reconfigure(former, new, t_r + tau, t_r, k_r))
        later = np.subtract(new, reconfigure(former, new, t_r + tau + 1.0, t_r, k_r))
        assert np.allclose(now, error * math.exp(-k_r * tau), atol=1e-12)
        assert np.allclose(later, now * math.exp(-k_r), atol=1e-12)
        # The node stays on the segment from the former to the new node (no overshoot).
        assert now[0] * error[1] - now[1] * error[0] == pytest.approx(0.0, abs=1e-12)
    assert reconfigure(former, new, t_r + 60.0, t_r, k_r) == pytest.approx(new, abs=1e-12)


@pytest.mark.parametrize("k_r", [0.0, -1.0, math.inf, math.nan])
def test_reconfigure_rejects_bad_rates(k_r: float) -> None:
    with pytest.raises(ValueError, match="k_r"):
        reconfigure((-5.0, 4.0), (-5.0, 0.0), 1.0, 0.0, k_r)


def test_reconfigure_rejects_bad_nodes_and_times() -> None:
    with pytest.raises(ValueError, match="former"):
        reconfigure((-5.0, math.nan), (-5.0, 0.0), 1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="new"):
        reconfigure((-5.0, 4.0), (-5.0,), 1.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="t_r"):
        reconfigure((-5.0, 4.0), (-5.0, 0.0), 1.0, math.inf, 1.0)


# ---------------------------------------------------------------------------------------------
# FormationSchedule


def test_schedule_holds_its_shape_until_a_switch() -> None:
    schedule = FormationSchedule("triangle")
    assert schedule.t_r is None
    assert np.array_equal(schedule.nodes(123.0), np.array(FORMATIONS["triangle"]))
    assert np.array_equal(schedule.rates(5.0), np.zeros((2, 2)))


def test_schedule_switch_matches_reconfigure_per_node() -> None:
    schedule = FormationSchedule("triangle", 3, k_r=0.4)
    schedule.switch_to("line", 2.0)
    former, new = formation_nodes("triangle", 3), formation_nodes("line", 3)
    assert np.array_equal(schedule.nodes(2.0), former)
    for t in (2.5, 4.0, 10.0):
        expected = [reconfigure(f, n, t, 2.0, 0.4) for f, n in zip(former, new)]
        assert np.allclose(schedule.nodes(t), expected, atol=1e-14)
    assert np.allclose(schedule.nodes(200.0), new, atol=1e-12)
    assert (schedule.shape, schedule.former_shape) == ("line", "triangle")


def test_schedule_rates_match_finite_differences() -> None:
    schedule = FormationSchedule("triangle", k_r=0.7)
    schedule.switch_to("line", 1.0)
    delta = 1e-6
    for t in (1.3, 2.0, 5.0):
        measured = (schedule.nodes(t + delta) - schedule.nodes(t - delta)) / (2 * delta)
        assert np.allclose(schedule.rates(t), measured, atol=1e-7)


def test_schedule_stays_continuous_across_repeated_switches() -> None:
    k_r, dt = 1.5, 1e-3
    schedule = FormationSchedule("triangle", 3, k_r=k_r)
    switches = {1000: "line", 1500: "abreast", 1501: "triangle", 4000: "line", 4000.5: "abreast"}
    previous = schedule.nodes(0.0)
    largest_step = 0.0
    for step in range(1, 6001):
        t = step * dt
        for when in (step, step + 0.5):
            if when in switches:
                before = schedule.nodes(t)
                schedule.switch_to(switches[when], t)
                assert np.array_equal(schedule.nodes(t), before)  # no jump at the switch
        now = schedule.nodes(t)
        largest_step = max(largest_step, float(np.max(np.abs(now - previous))))
        previous = now
    # Nodes are at most ~20 m apart, so one step moves a node by at most k_r * 20 m * dt.
    assert largest_step <= k_r * 20.0 * dt
    assert largest_step > 0.0


def test_switch_mid_switch_starts_from_the_current_nodes() -> None:
    schedule = FormationSchedule("triangle", k_r=1.0)
    schedule.switch_to("line", 0.0)
    midway = schedule.nodes(1.0)
    schedule.switch_to("triangle", 1.0)
    expected = midway + (1.0 - math.exp(-1.0)) * (np.array(FORMATIONS["triangle"]) - midway)
    assert np.allclose(schedule.nodes(2.0), expected, atol=1e-14)


def test_schedule_accepts_custom_nodes_and_rejects_bad_switches() -> None:
    schedule = FormationSchedule([[-4.0, 1.0], [-8.0, -1.0], [-12.0, 0.0]], k_r=0.5)
    assert schedule.n_followers == 3 and schedule.shape == "custom"
    schedule.switch_to("line", 1.0)
    assert np.allclose(schedule.nodes(100.0), formation_nodes("line", 3), atol=1e-12)
    with pytest.raises(ValueError, match="before the previous switch"):
        schedule.switch_to("triangle", 0.5)
    with pytest.raises(ValueError, match="followers"):
        schedule.switch_to([[-5.0, 0.0]], 2.0)
    with pytest.raises(ValueError, match="unknown formation"):
        schedule.switch_to("diamond", 2.0)
    with pytest.raises(ValueError, match="k_r"):
        FormationSchedule("line", k_r=0.0)
    with pytest.raises(ValueError, match="followers"):
        FormationSchedule([[-5.0, 0.0]], n_followers=2)
