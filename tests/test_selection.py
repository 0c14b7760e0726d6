"""Tests of the hierarchical action selection (baselines.mca_analytic.selection)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.mca_analytic.control_law import target_reaching_control
from baselines.mca_analytic.limit_cycle import predicted_obstacle
from baselines.mca_analytic.selection import (
    TRACKING_GAINS,
    WAYPOINT_GAINS,
    MCAConfig,
    closest_hindering,
    enclosing_ellipse,
    mca_command,
)
from mca_gym.simulator.geometry import to_frame, wrap_angle
from mca_gym.simulator.vehicle import VehicleParams, integrate_arc, rate_limit

PARAMS = VehicleParams()
CONFIG = MCAConfig()
#: The waypoint law with the stiff tracking gains and the distance term as printed: it turns
#: hard toward its target line, which is what the cut guard exists for.
STIFF = {"waypoint_gains": TRACKING_GAINS, "distance_scale": math.inf}
T_S = CONFIG.control_period
STEP = PARAMS.steer_rate_max * T_S  # steering change the actuator follows in one period


def distance_to_ellipse(px, py, h, k, a, b, omega, n=4000):
    """Distance from a point to an ellipse's boundary (negative inside), dense sampling."""
    c, s = math.cos(omega), math.sin(omega)
    lx, ly = c * (px - h) + s * (py - k), -s * (px - h) + c * (py - k)
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    dist = float(np.min(np.hypot(a * np.cos(t) - lx, b * np.sin(t) - ly)))
    return -dist if (lx / a) ** 2 + (ly / b) ** 2 < 1.0 else dist


def simulate(start, waypoint, obstacles, duration=60.0, config=CONFIG):
    """Closed loop written here: world -> ego frame, mca_command, rate limits, eq. 6 per step.

    waypoint = (x, y, theta, v_T) in the world; obstacles = list of (h, k, a, b, omega)."""
    x, y, th = start
    v, gamma = 0.0, 0.0
    log = []
    for i in range(int(round(duration / T_S))):
        d = math.hypot(waypoint[0] - x, waypoint[1] - y)
        if d <= 0.5:
            break
        ex, ey = to_frame(waypoint[0], waypoint[1], x, y, th)
        ego_obs = []
        for h, k, a, b, om in obstacles:
            hx, hy = to_frame(h, k, x, y, th)
            ego_obs.append((hx, hy, a, b, om - th))
        v_cmd, g_cmd, mode = mca_command(
            v, gamma, (ex, ey, wrap_angle(waypoint[2] - th), waypoint[3]),
            np.array(ego_obs, dtype=float).reshape(-1, 5), PARAMS, config,
        )
        log.append(dict(t=i * T_S, x=x, y=y, v=v, gamma=gamma, v_cmd=v_cmd, g_cmd=g_cmd, mode=mode, d=d))
        v = rate_limit(v, v_cmd, PARAMS.accel_max, T_S)
        gamma = rate_limit(gamma, g_cmd, PARAMS.steer_rate_max, T_S)
        x, y, th = integrate_arc(x, y, th, v, gamma, PARAMS.wheelbase, T_S)
    return log, (x, y, th)


@pytest.mark.parametrize(
    "obstacle, side",
    [
        # the ego ordinate of the start in R_OT: obstacle centre above the line -> y_RO < 0
        ((8.0, 0.5, 2.0, 1.0, 0.0), -1),
        ((8.0, -0.5, 2.0, 1.0, 0.0), +1),
        ((8.0, 0.3, 2.0, 1.0, 0.7), -1),
        ((8.0, -0.2, 2.0, 1.0, -1.2), +1),
    ],
)
def test_goes_round_the_obstacle_on_the_rule_side_and_reaches_the_waypoint(obstacle, side):
    h, k, a, b, om = obstacle
    waypoint = (16.0, 0.0, 0.0, 0.0)
    # direction rule by hand: X_OT = (8, -k)/|.| from (8, k) to (16, 0); the start is at (-8, -k)
    # from the centre, so y_RO = (k * -8 + 8 * -k)/|.| = -16 k/|.|: the sign of -k. y_RO >= 0 gives
    # clockwise (r = +1), round the top (y > k) for a vehicle coming from the left
    u = np.array([16.0 - h, -k]) / math.hypot(16.0 - h, k)
    y_ro = -u[1] * (0.0 - h) + u[0] * (0.0 - k)
    assert np.sign(y_ro) == side
    log, (x, y, _) = simulate((0.0, 0.0, 0.0), waypoint, [obstacle])
    assert math.hypot(x - 16.0, y) <= 0.5  # reached
    # the side: where the path crosses the obstacle's centre abscissa
    i = min(range(len(log)), key=lambda j: abs(log[j]["x"] - h))
    assert np.sign(log[i]["y"] - k) == side
    # never inside the obstacle grown by R_R, nor closer than R_R to the obstacle itself
    for row in log:
        lx = (row["x"] - h) * math.cos(om) + (row["y"] - k) * math.sin(om)
        ly = -(row["x"] - h) * math.sin(om) + (row["y"] - k) * math.cos(om)
        assert (lx / (a + PARAMS.radius)) ** 2 + (ly / (b + PARAMS.radius)) ** 2 > 1.0
        assert distance_to_ellipse(row["x"], row["y"], h, k, a, b, om) > PARAMS.radius
    modes = [row["mode"] for row in log]
    assert "avoid" in modes and "target" in modes
    switches = [j for j in range(1, len(modes)) if modes[j] != modes[j - 1]]
    assert switches
    # the commanded steering never jumps more than the actuator follows in one period
    g = np.array([row["g_cmd"] for row in log])
    assert np.max(np.abs(np.diff(g))) <= STEP + 1e-12
    assert all(abs(g[j] - g[j - 1]) <= STEP + 1e-12 for j in switches)
    assert np.max(np.abs(g)) <= PARAMS.gamma_max


@pytest.mark.parametrize("obstacle", [(8.0, 0.5, 2.0, 1.0, 0.0), (9.0, 0.8, 2.5, 0.6, 0.0)])
def test_cut_guard_keeps_the_clearance_the_paper_rule_alone_loses(obstacle):
    """Past x_RO = 0 the paper hands over to the target law, which cuts back toward the target
    line across the obstacle's rear half; the guard keeps the limit cycle's steering there."""
    clearances = {}
    for guard in (True, False):
        config = MCAConfig(cut_guard=guard, **STIFF)
        log, _ = simulate((0.0, 0.0, 0.0), (16.0, 0.0, 0.0, 0.0), [obstacle], config=config)
        clearances[guard] = min(distance_to_ellipse(row["x"], row["y"], *obstacle) for row in log)
    assert clearances[False] < PARAMS.radius < PARAMS.radius + 0.25 < clearances[True]


def test_command_is_saturated_and_rate_limited_from_the_measured_state():
    # the law alone would command full left lock (target far to the left) and v_max
    waypoint = (5.0, 10.0, 1.0, 2.0)
    v_law, g_law = target_reaching_control((0, 0, 0), (*waypoint, 0.0))
    assert g_law > PARAMS.gamma_max and v_law > PARAMS.v_max
    v, g, mode = mca_command(0.0, -0.5, waypoint, np.zeros((0, 5)), PARAMS, CONFIG)
    assert mode == "target"
    assert g == pytest.approx(-0.5 + STEP)
    assert v == pytest.approx(PARAMS.accel_max * T_S)
    v, g, _ = mca_command(2.0, 0.45, waypoint, np.zeros((0, 5)), PARAMS, CONFIG)
    assert g == pytest.approx(PARAMS.gamma_max) and v == pytest.approx(PARAMS.v_max)


def test_commands_stay_in_range_for_random_inputs():
    rng = np.random.default_rng(4)
    for _ in range(400):
        speed, steering = rng.uniform(0, 2), rng.uniform(-0.5, 0.5)
        wp = (rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-4, 4), rng.choice([0.0, 1.5]))
        n = rng.integers(0, 4)
        obs = np.column_stack(
            [rng.uniform(-15, 15, (n, 2)), rng.uniform(0.3, 3, (n, 2)), rng.uniform(-3, 3, n)]
        )
        v, g, mode = mca_command(speed, steering, wp, obs, PARAMS, CONFIG)
        assert mode in ("target", "avoid", "recover")
        assert 0.0 <= v <= PARAMS.v_max and abs(g) <= PARAMS.gamma_max
        assert abs(v - speed) <= PARAMS.accel_max * T_S + 1e-12
        assert abs(g - steering) <= STEP + 1e-12


def test_first_avoidance_command_turns_to_the_rule_side():
    # obstacle slightly below the line to the waypoint: y_RO > 0, clockwise, pass above (left)
    obs = np.array([[6.0, -0.3, 2.0, 1.0, 0.0]])
    v, g, mode = mca_command(1.0, 0.0, (14.0, 0.0, 0.0, 1.5), obs, PARAMS, CONFIG)
    assert mode == "avoid" and g > 0.0
    obs[0, 1] = 0.3
    v, g, mode = mca_command(1.0, 0.0, (14.0, 0.0, 0.0, 1.5), obs, PARAMS, CONFIG)
    assert mode == "avoid" and g < 0.0


def test_obstacles_behind_or_off_the_way_are_ignored():
    wp = (10.0, 0.0, 0.0, 1.5)
    for obs in ([-5.0, 0.0, 2.0, 1.0, 0.0], [5.0, 6.0, 2.0, 1.0, 0.0], [14.0, 0.0, 2.0, 1.0, 0.0]):
        _, _, mode = mca_command(1.0, 0.0, wp, np.array([obs]), PARAMS, CONFIG)
        assert mode == "target"
    v_free, g_free, _ = mca_command(1.0, 0.0, wp, np.zeros((0, 5)), PARAMS, CONFIG)
    behind = np.array([[-5.0, 0.0, 2.0, 1.0, 0.0]])
    assert (v_free, g_free) == mca_command(1.0, 0.0, wp, behind, PARAMS, CONFIG)[:2]


def test_closest_hindering_is_the_one_met_first():
    obs = np.array([[12.0, 0.0, 1.0, 1.0, 0.0], [6.0, 0.5, 1.0, 1.0, 0.0], [6.0, 9.0, 1.0, 1.0, 0.0]])
    assert closest_hindering(obs, (20.0, 0.0), PARAMS.radius, CONFIG.margin) == 1
    assert closest_hindering(obs[[0, 2]], (20.0, 0.0), PARAMS.radius, CONFIG.margin) == 0
    assert closest_hindering(obs[[2]], (20.0, 0.0), PARAMS.radius, CONFIG.margin) is None


def test_recovers_from_a_waypoint_behind_and_never_stops_for_good():
    # final waypoint behind the car, theta_T = pi: outside condition (9); eq. 10 gives v <= 0
    wp = (-8.0, 2.0, math.pi, 0.0)
    v, g, mode = mca_command(0.0, 0.0, wp, np.zeros((0, 5)), PARAMS, CONFIG)
    assert mode == "recover" and v > 0.0 and g > 0.0
    log, (x, y, _) = simulate((0.0, 0.0, 0.0), wp, [], duration=60.0)
    assert math.hypot(x - wp[0], y - wp[1]) <= 0.5
    assert any(row["mode"] == "recover" for row in log) and any(row["mode"] == "target" for row in log)
    assert min(row["v"] for row in log[5:]) > 0.0  # moving all along after the start


def test_final_target_reached_stops_without_recovery():
    wp = (0.3, 0.1, math.pi / 2, 0.0)  # within stop_radius, heading far off: no recovery loop
    v, _, mode = mca_command(0.0, 0.0, wp, np.zeros((0, 5)), PARAMS, CONFIG)
    assert mode == "target"


def test_config_rejects_bad_values():
    with pytest.raises(ValueError):
        MCAConfig(margin=0.0)
    with pytest.raises(ValueError):
        MCAConfig(R_S=-1.0)
    with pytest.raises(ValueError):
        MCAConfig(mu=float("inf"))


def test_guard_margin_keeps_the_law_from_turning_into_a_near_obstacle():
    """Within guard_margin of an ellipse of influence that does not hinder the straight way, the
    waypoint law (here pulled toward its target line, to the left) turns toward the obstacle
    more than its limit cycle: the cycle's command replaces it; with guard_margin = 0 it does not."""
    obstacle = [(1.5, 3.0, 1.0, 1.0, 0.0)]  # ellipse of influence: circle of 2.7 m, 0.65 m away
    waypoint = (20.0, 0.0, -1.0, 1.5)
    config = MCAConfig(**STIFF)
    assert closest_hindering(np.array(obstacle), waypoint[:2], PARAMS.radius, config.margin) is None
    v_free, g_free, mode_free = mca_command(1.5, 0.3, waypoint, np.zeros((0, 5)), PARAMS, config)
    assert mode_free == "target" and g_free > 0.3  # turning left, toward the obstacle
    v, g, mode = mca_command(1.5, 0.3, waypoint, obstacle, PARAMS, config)
    assert mode == "avoid" and g < g_free
    unguarded = MCAConfig(guard_margin=0.0, **STIFF)
    assert mca_command(1.5, 0.3, waypoint, obstacle, PARAMS, unguarded) == (v_free, g_free, "target")


def test_waypoint_gains_meet_the_loop_gain_bound_of_the_control_law_docstring():
    """K_theta + K_d L_d / K_o <= 4/9 cos^2(60 deg) / (v_max T_s): the sampled heading loop gain
    g = v T_s k stays at or below 4/9 (real roots of z^2 - (1 - 3g/4) z + g/4) up to 60 deg."""
    k = WAYPOINT_GAINS.K_theta + WAYPOINT_GAINS.K_d * CONFIG.distance_scale / WAYPOINT_GAINS.K_o
    assert k == pytest.approx(0.525)
    g_max = PARAMS.v_max * T_S * k / math.cos(math.pi / 3) ** 2
    assert g_max <= 4.0 / 9.0
    # the roots are real at that gain, complex (oscillating) for the paper's gains at 15 m
    assert (1 - 0.75 * g_max) ** 2 - g_max >= 0.0
    g_paper = PARAMS.v_max * T_S * (TRACKING_GAINS.K_theta + TRACKING_GAINS.K_d * 15.0 / TRACKING_GAINS.K_o)
    assert (1 - 0.75 * g_paper) ** 2 - g_paper < 0.0


def test_waypoint_law_steers_without_weave_on_a_long_leg_where_the_paper_gains_weave():
    """Closed loop (1 rad/s steering actuator, T_s = 0.1 s): a waypoint 16 m ahead and 12 m to the
    side whose theta_T is 60 deg from the bearing, so the car approaches at a large e_theta. The
    paper's gains spend many steps at the steering-rate limit; the waypoint gains almost none."""
    share = {}
    for name, config in (("paper", MCAConfig(**STIFF)), ("smooth", CONFIG)):
        log, _ = simulate((0.0, 0.0, 0.0), (16.0, 12.0, math.radians(97.0), 1.5), [], duration=12.0, config=config)
        g = np.array([row["gamma"] for row in log])
        share[name] = float(np.mean(np.abs(np.diff(g)) >= 0.999 * STEP))
    assert share["paper"] > 0.5  # a triangle wave at the rate limit (72% measured)
    assert share["smooth"] < 0.12  # the two ramps into a turn (9% measured)


# --------------------------------------------------------------------------- moving obstacles


def _random_inputs(rng, n):
    for _ in range(n):
        speed, steering = rng.uniform(0, 2), rng.uniform(-0.5, 0.5)
        wp = (rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-4, 4), rng.choice([0.0, 1.5]))
        k = int(rng.integers(0, 6))
        obs = np.column_stack([rng.uniform(-12, 12, (k, 2)), rng.uniform(0.3, 3, (k, 2)), rng.uniform(-3, 3, k)])
        yield speed, steering, wp, obs


def test_zero_velocities_give_exactly_the_static_selection():
    rng = np.random.default_rng(21)
    modes = set()
    for speed, steering, wp, obs in _random_inputs(rng, 600):
        static = mca_command(speed, steering, wp, obs, PARAMS, CONFIG)
        zeros = np.zeros((len(obs), 2))
        assert mca_command(speed, steering, wp, obs, PARAMS, CONFIG, obstacle_velocities=zeros) == static
        assert mca_command(speed, steering, wp, obs.tolist(), PARAMS, CONFIG) == static  # rows as lists
        modes.add(static[2])
    assert modes == {"target", "avoid", "recover"}


def test_moving_obstacle_is_judged_where_it_will_be():
    """Crossing obstacles (semi-axes 0.5 m, 0.5 m/s): prediction at the time of closest approach
    to the car heading for the waypoint at max(speed, prediction_speed) = 1 m/s."""
    wp = (20.0, 0.0, 0.0, 1.5)
    # 5.5 m to the right of the way, coming across: the static view sees nothing in the way
    ahead = [(10.0, -5.5, 0.5, 0.5, 0.0)]
    assert mca_command(1.0, 0.0, wp, ahead, PARAMS, CONFIG)[2] == "target"
    v, g, mode = mca_command(1.0, 0.0, wp, ahead, PARAMS, CONFIG, obstacle_velocities=[(0.0, 0.5)])
    assert mode == "avoid"
    # the same as a static obstacle at the predicted centre, grown by 0.5 m/s * reaction_time:
    # relative velocity (-1, 0.5), t* = (10 + 2.75) / 1.25 = 10.2 s capped at 6 s -> centre
    # (10, -2.5), whose ellipse of influence (2.7 m) reaches over the way
    assert CONFIG.prediction_horizon == 6.0 and CONFIG.reaction_time == 1.0
    as_static = mca_command(1.0, 0.0, wp, [(10.0, -2.5, 1.0, 1.0, 0.0)], PARAMS, CONFIG)
    assert (v, g) == pytest.approx(as_static[:2]) and as_static[2] == "avoid"
    # on the way now but leaving it (moving up): t* = 7.4 s capped at 6 s -> centre (10, 4.5), clear
    leaving = [(10.0, 1.5, 0.5, 0.5, 0.0)]
    assert mca_command(1.0, 0.0, wp, leaving, PARAMS, CONFIG)[2] == "avoid"
    assert mca_command(1.0, 0.0, wp, leaving, PARAMS, CONFIG, obstacle_velocities=[(0.0, 0.5)])[2] == "target"
    with pytest.raises(ValueError):
        mca_command(1.0, 0.0, wp, leaving, PARAMS, CONFIG, obstacle_velocities=np.zeros((2, 2)))


def _points_in(inf, n=200):
    h, k, a, b, om = inf[:5]
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    x, y = a * np.cos(t), b * np.sin(t)
    return h + np.cos(om) * x - np.sin(om) * y, k + np.sin(om) * x + np.cos(om) * y


def test_enclosing_ellipse_contains_its_members():
    rng = np.random.default_rng(8)
    for _ in range(100):
        members = []
        for _ in range(int(rng.integers(2, 4))):
            h, k, om = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-3, 3)
            a, b = rng.uniform(1.7, 4.0), rng.uniform(1.7, 4.0)
            members.append((h, k, a, b, om, math.cos(om), math.sin(om), 0.0, 0.0))
        h, k, a, b, om = enclosing_ellipse(members)[:5]
        for inf in members:
            px, py = _points_in(inf)
            lx = np.cos(om) * (px - h) + np.sin(om) * (py - k)
            ly = -np.sin(om) * (px - h) + np.cos(om) * (py - k)
            assert np.all((lx / a) ** 2 + (ly / b) ** 2 <= 1.0)


def test_a_moving_obstacle_crossing_a_static_one_is_avoided_with_it():
    """A moving obstacle whose ellipse of influence overlaps a static one's (it is about to pass
    through it): the two are avoided as their enclosing ellipse, whatever the gap between them."""
    wp = (24.0, 0.0, 0.0, 1.5)
    static = (10.0, 0.5, 1.0, 0.8, 0.3)
    moving = (10.0, -3.0, 0.5, 0.5, 0.0)  # 3.5 m below, crossing up at 0.3 m/s
    obstacles = [static, moving]
    vel = [(0.0, 0.0), (0.0, 0.3)]
    v, g, mode = mca_command(1.0, 0.0, wp, obstacles, PARAMS, CONFIG, obstacle_velocities=vel)
    grow = PARAMS.radius + CONFIG.margin
    # the members as the selection predicts them (t* capped at 6 s: centre (10, -1.2), +0.3 m)
    x, y, extra = predicted_obstacle(moving[:2], vel[1], (1.0, 0.0), CONFIG.prediction_horizon, CONFIG.reaction_time)
    a_s, b_s = static[2] + grow, static[3] + grow
    members = [
        (static[0], static[1], a_s, b_s, static[4], math.cos(static[4]), math.sin(static[4]), 0.0, 0.0),
        (x, y, moving[2] + grow + extra, moving[3] + grow + extra, 0.0, 1.0, 0.0, *vel[1]),
    ]
    h, k, a, b, om = enclosing_ellipse(members)[:5]
    merged = mca_command(1.0, 0.0, wp, [(h, k, a - grow, b - grow, om)], PARAMS, CONFIG)
    assert mode == "avoid" and (v, g) == pytest.approx(merged[:2])
    unmerged = mca_command(1.0, 0.0, wp, obstacles, PARAMS, MCAConfig(merge_moving=False), obstacle_velocities=vel)
    assert unmerged[:2] != pytest.approx(merged[:2])


def test_config_rejects_bad_moving_obstacle_values():
    for kwargs in ({"prediction_horizon": -1.0}, {"reaction_time": float("nan")}, {"prediction_speed": 0.0},
                   {"guard_margin": -0.1}, {"line_scale": 0.0}):
        with pytest.raises(ValueError):
            MCAConfig(**kwargs)
    assert MCAConfig(line_scale=math.inf).line_scale == math.inf


def test_overlap_test_against_dense_sampling():
    from baselines.mca_analytic.selection import _overlap

    rng = np.random.default_rng(13)
    decided = {True: 0, False: 0}
    for _ in range(400):
        pair = []
        for _ in range(2):
            h, k, om = rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(-3, 3)
            pair.append((h, k, rng.uniform(1.7, 4.0), rng.uniform(1.7, 4.0), om, math.cos(om), math.sin(om), 0.0, 0.0))
        p, q = pair
        # dense: the least level of each boundary in the other, and the centres
        levels = []
        for inner, outer in ((p, q), (q, p)):
            px, py = _points_in(inner, 2000)
            h, k, a, b, om = outer[:5]
            lx = np.cos(om) * (px - h) + np.sin(om) * (py - k)
            ly = -np.sin(om) * (px - h) + np.cos(om) * (py - k)
            levels.append(np.min((lx / a) ** 2 + (ly / b) ** 2))
        least = min(levels)
        if least < 0.9:
            assert _overlap(p, q) and _overlap(q, p)
            decided[True] += 1
        elif least > 1.0:
            assert not _overlap(p, q) and not _overlap(q, p)
            decided[False] += 1
    assert decided[True] > 50 and decided[False] > 50


def test_closest_hindering_matches_the_limit_cycle_module_tests():
    """The selection's inlined hindering test and entry fraction against is_hindering and
    segment_entry_fraction of baselines.mca_analytic.limit_cycle."""
    from baselines.mca_analytic.limit_cycle import influence_ellipse, is_hindering, segment_entry_fraction

    rng = np.random.default_rng(17)
    found = 0
    for _ in range(500):
        goal = tuple(rng.uniform(-20, 20, 2))
        obs = np.column_stack([rng.uniform(-15, 15, (4, 2)), rng.uniform(0.3, 3, (4, 2)), rng.uniform(-3, 3, 4)])
        best, expected = None, None
        for row, (h, k, a, b, om) in enumerate(obs):
            a_lc, b_lc = influence_ellipse(a, b, PARAMS.radius, CONFIG.margin)
            if is_hindering((0.0, 0.0), goal, (h, k), a_lc, b_lc, om):
                t = segment_entry_fraction((0.0, 0.0), goal, (h, k), a_lc, b_lc, om)
                key = (1.0 if t is None else t, math.hypot(h, k))
                if best is None or key < best:
                    best, expected = key, row
        assert closest_hindering(obs, goal, PARAMS.radius, CONFIG.margin) == expected
        found += expected is not None
    assert found > 100


@pytest.mark.parametrize("start", [(-10.0, 2.0, 0.0), (-8.0, -3.0, 0.4), (-12.0, 4.0, -0.5), (-9.0, 0.0, 0.6), (-20.0, 6.0, 0.3)])
def test_the_mca_stops_within_0_1_m_of_a_static_final_target(start):
    """The waypoint law with its final approach (tracking gains within 3 m of a final target),
    run on the env's actuator model (2 substeps per period) for 60 s without the E_dis stop."""
    config = MCAConfig(stop_radius=0.05)
    x, y, th = start
    v = gamma = 0.0
    for _ in range(600):
        ex, ey = to_frame(0.0, 0.0, x, y, th)
        v_cmd, g_cmd, _ = mca_command(v, gamma, (ex, ey, wrap_angle(-th), 0.0), np.zeros((0, 5)), PARAMS, config)
        for _ in range(2):
            v = rate_limit(v, v_cmd, PARAMS.accel_max, T_S / 2)
            gamma = rate_limit(gamma, g_cmd, PARAMS.steer_rate_max, T_S / 2)
            x, y, th = integrate_arc(x, y, th, v, gamma, PARAMS.wheelbase, T_S / 2)
    assert math.hypot(x, y) < 0.1 and v < 0.05
    # without the final approach the same start may stop beside the target and circle in recovery
    assert MCAConfig().final_approach_radius == 3.0
