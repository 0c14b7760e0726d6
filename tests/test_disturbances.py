"""Disturbances (mca_gym.disturbances): each one does measurably what it says, seeded episodes
repeat, all-off changes nothing, bad keys and values are refused, the noisy variants pass the
official checkers, and the policy-facing vehicle parameters stay nominal."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence

import mca_gym  # noqa: F401
from mca_gym.disturbances import NOISY_WAYPOINT, Disturbances, LeaderLink, load_disturbances
from mca_gym.simulator.vehicle import VehicleParams, action_to_command

VP = VehicleParams()
#: A stationary probe: the vehicle at the origin facing +x, ellipses at known places (ranked
#: scores 1 m apart, so a map error of 0.1 m never swaps their rows), walls around.
PROBE = {
    "start": [0.0, 0.0, 0.0],
    "waypoints": [[20.0, 5.0], [40.0, 0.0]],
    "obstacles": [
        {"center": [6.5, 0.0], "axes": [1.0, 0.6], "angle": 0.3},
        {"center": [0.0, 6.0], "axes": [1.5, 0.8], "angle": -0.4},
        {"center": [-7.5, -1.0], "axes": [0.8, 0.8]},
        {"center": [1.0, -5.0], "axes": [2.0, 1.0], "angle": 1.0},
    ],
    "walls": [[[-9.0, -9.0], [9.0, -9.0]], [[9.0, -9.0], [9.0, 9.0]], [[9.0, 9.0], [-9.0, 9.0]],
              [[-9.0, 9.0], [-9.0, -9.0]], [[9.0, 9.0], [50.0, 9.0]]],
    "time_limit": 300.0,
}
STOP = np.array([-1.0, 0.0], dtype=np.float32)  # v_min = 0 and straight wheels: the vehicle stays put


def make(disturbances=None, **kwargs):
    return gym.make("MCAWaypoint-v0", disturbances=disturbances, disable_env_checker=True, **kwargs).unwrapped


def stationary_obs(disturbances, steps, seed=0):
    """Observations of a vehicle standing at the origin of PROBE, and the env."""
    env = make(disturbances, scenario=PROBE)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, *_ = env.step(STOP)
        out.append(obs)
    return out, env


# --------------------------------------------------------------------------------- the config
@pytest.mark.parametrize(
    "bad, name",
    [
        ({"lidar_noise": 0.1}, "lidar_noise"),
        ({"lidar_noise_std": -0.1}, "disturbances.lidar_noise_std"),
        ({"lidar_noise_std": "0.1"}, "disturbances.lidar_noise_std"),
        ({"lidar_dropout": 1.5}, "disturbances.lidar_dropout"),
        ({"map_noise_std": math.nan}, "disturbances.map_noise_std"),
        ({"map_angle_noise_std": 4.0}, "disturbances.map_angle_noise_std"),
        ({"map_noise_per_step": 1}, "disturbances.map_noise_per_step"),
        ({"pose_noise_std": math.inf}, "disturbances.pose_noise_std"),
        ({"heading_noise_std": None}, "disturbances.heading_noise_std"),
        ({"action_noise_std": 11.0}, "disturbances.action_noise_std"),
        ({"actuator_delay_steps": 1.5}, "disturbances.actuator_delay_steps"),
        ({"actuator_delay_steps": -1}, "disturbances.actuator_delay_steps"),
        ({"steering_bias": 5.0}, "disturbances.steering_bias"),
        ({"wheelbase_scale": 0.0}, "disturbances.wheelbase_scale"),
        ({"speed_gain": True}, "disturbances.speed_gain"),
        ({"steering_gain_range": [1.2, 0.8]}, "disturbances.steering_gain_range"),
        ({"speed_gain_range": [0.9]}, "disturbances.speed_gain_range"),
        ({"wheelbase_scale_range": [0.9, 20.0]}, "disturbances.wheelbase_scale_range[1]"),
        ({"wheelbase_scale": 1.1, "wheelbase_scale_range": [0.9, 1.1]}, "disturbances.wheelbase_scale"),
        ({"leader_state_loss": -0.1}, "disturbances.leader_state_loss"),
        ({1: 0.1}, "disturbances keys must be strings"),
    ],
)
def test_bad_disturbances_raise_one_value_error_naming_them(bad, name):
    with pytest.raises(ValueError, match=name.replace("[", r"\[").replace("]", r"\]")):
        load_disturbances(bad)
    with pytest.raises(ValueError, match=name.replace("[", r"\[").replace("]", r"\]")):
        make(bad)


def test_formation_keys_are_refused_by_the_waypoint_env():
    with pytest.raises(ValueError, match="disturbances.leader_state_delay_steps applies to the formation env only"):
        make({"leader_state_delay_steps": 2})


def test_wrong_type_and_bad_file_raise_value_error(tmp_path):
    with pytest.raises(ValueError, match="disturbances must be a dict"):
        load_disturbances(0.1)
    with pytest.raises(ValueError, match="missing.yaml"):
        load_disturbances(tmp_path / "missing.yaml")
    bad = tmp_path / "list.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ValueError, match="must hold a mapping"):
        load_disturbances(bad)


def test_yaml_file_dict_and_dataclass_give_the_same_config(tmp_path):
    path = tmp_path / "noise.yaml"
    path.write_text("lidar_noise_std: 0.05\nactuator_delay_steps: 2\nwheelbase_scale_range: [0.9, 1.1]\n")
    want = Disturbances(lidar_noise_std=0.05, actuator_delay_steps=2, wheelbase_scale_range=(0.9, 1.1))
    assert load_disturbances(path) == load_disturbances(str(path)) == want
    assert load_disturbances(want.changed()) == want
    assert make(str(path)).disturbances == want
    assert want.changed() == {"lidar_noise_std": 0.05, "actuator_delay_steps": 2, "wheelbase_scale_range": [0.9, 1.1]}


# ---------------------------------------------------------------------- all off, determinism
def rollout(env, seed, steps=120):
    obs, _ = env.reset(seed=seed, options={"layout_seed": 1_000_003})
    rng = np.random.default_rng(5)
    out = [obs]
    for _ in range(steps):
        a = np.array([0.3, 0.0]) + rng.normal(0.0, 0.4, 2)
        obs, reward, terminated, truncated, info = env.step(np.clip(a, -1, 1).astype(np.float32))
        out.append((obs, reward, terminated, truncated, info["pose"]))
        if terminated or truncated:
            break
    return out


@pytest.mark.parametrize("off", [{}, Disturbances(), {"lidar_noise_std": 0.0, "wheelbase_scale": 1.0}])
def test_all_off_is_identical_to_no_disturbances(off):
    assert make(off)._disturbance is None
    assert data_equivalence(rollout(make(off), 3), rollout(make(None), 3), exact=True)


def test_same_seed_same_noisy_episode_other_seed_another():
    a, b, c = (rollout(make(NOISY_WAYPOINT), s) for s in (3, 3, 4))
    assert data_equivalence(a, b, exact=True)
    assert not data_equivalence(a, c)


def test_unseeded_resets_continue_the_disturbance_generator():
    env = make({"lidar_noise_std": 0.1}, scenario=PROBE)
    first, _ = env.reset(seed=2)
    again, _ = env.reset()
    assert not np.array_equal(first["lidar"], again["lidar"])
    replay, _ = make({"lidar_noise_std": 0.1}, scenario=PROBE).reset(seed=2)
    assert np.array_equal(first["lidar"], replay["lidar"])


def test_the_layout_draws_do_not_change_with_disturbances():
    plain, noisy = make(None, seed_set="validation"), make(NOISY_WAYPOINT, seed_set="validation")
    for seed in (0, 1, 2):
        plain.reset(seed=seed)
        noisy.reset(seed=seed)
        assert plain.scenario == noisy.scenario


# ---------------------------------------------------------------------------------- sensing
def test_lidar_noise_std_matches_the_setting():
    sigma = 0.05
    obs, env = stationary_obs({"lidar_noise_std": sigma}, 300)
    true = env.lidar.scan(env.world)
    ok = (true > 0.5) & (true < env.lidar.max_range - 0.5)  # no clipping within 10 sigma
    err = np.array([o["lidar"][ok] - true[ok] for o in obs], dtype=np.float64)
    assert err.size > 3000
    assert abs(err.mean()) < 3 * sigma / math.sqrt(err.size)
    assert err.std() == pytest.approx(sigma, rel=0.04)


def test_lidar_dropout_rate_matches_the_setting():
    p = 0.2
    obs, env = stationary_obs({"lidar_dropout": p}, 150)
    true = env.lidar.scan(env.world)
    ok = true < env.lidar.max_range - 1e-6
    dropped = np.array([o["lidar"][ok] == env.lidar.max_range for o in obs])
    others = np.array([o["lidar"][ok] for o in obs])[~dropped]
    assert dropped.mean() == pytest.approx(p, abs=4 * math.sqrt(p * (1 - p) / dropped.size))
    assert np.allclose(others, np.broadcast_to(true[ok], dropped.shape)[~dropped], atol=1e-5)


def obstacle_rows(obs):
    return np.array([o["obstacles"][o["obstacle_mask"] > 0.5] for o in obs], dtype=np.float64)


def test_map_noise_is_fixed_per_episode_by_default_and_redrawn_per_step_on_request():
    exact = obstacle_rows(stationary_obs(None, 1)[0])[0]
    fixed = obstacle_rows(stationary_obs({"map_noise_std": 0.1, "map_angle_noise_std": 0.05}, 5)[0])
    assert np.array_equal(fixed[0], fixed[-1]) and not np.allclose(fixed[0], exact)
    per_step = obstacle_rows(stationary_obs({"map_noise_std": 0.1, "map_noise_per_step": True}, 400)[0])
    assert not np.allclose(per_step[0], per_step[1])
    # Rows ranked by distance: the probe's four ellipses keep their order within this noise.
    err = per_step - exact[None]
    centre, axes = err[..., 0:2].ravel(), err[..., 4:6].ravel()
    assert centre.std() == pytest.approx(0.1, rel=0.05) and axes.std() == pytest.approx(0.1, rel=0.05)
    assert np.allclose(err[..., 6:8], 0.0)
    # The lidar sees the true ellipses.
    env = stationary_obs({"map_noise_std": 0.3}, 0)[1]
    assert np.allclose(env.last_lidar, env.lidar.scan(env.world), atol=1e-5)


def test_map_angle_noise_turns_each_ellipse_by_its_drawn_angle():
    sigma = 0.05
    deltas = []
    exact = obstacle_rows(stationary_obs(None, 0)[0])[0]
    for seed in range(60):
        rows = obstacle_rows(stationary_obs({"map_angle_noise_std": sigma}, 0, seed)[0])[0]
        two_omega = np.arctan2(rows[:, 3], rows[:, 2]) - np.arctan2(exact[:, 3], exact[:, 2])
        deltas.append(0.5 * np.angle(np.exp(1j * two_omega)))
        assert np.allclose(rows[:, [0, 1, 4, 5]], exact[:, [0, 1, 4, 5]], atol=1e-5)
    assert np.std(deltas) == pytest.approx(sigma, rel=0.12)  # 240 draws: std error ~5%


def test_obstacle_velocity_noise_std_matches_the_setting():
    rows = obstacle_rows(stationary_obs({"obstacle_velocity_noise_std": 0.2}, 300)[0])
    vel = rows[..., 6:8].ravel()
    assert vel.std() == pytest.approx(0.2, rel=0.05) and abs(vel.mean()) < 0.02


def test_pose_noise_moves_the_waypoint_and_the_obstacles_by_the_position_error():
    obs, env = stationary_obs({"pose_noise_std": 0.05}, 400)
    exact = stationary_obs(None, 0)[0][0]
    wp = np.array([o["waypoint"][:2] for o in obs], dtype=np.float64) - exact["waypoint"][:2]
    assert wp.std(axis=0) == pytest.approx([0.05, 0.05], rel=0.08)
    # The same error for every world-fixed point of one observation: obstacle centres shift alike.
    ob = obstacle_rows(obs)[..., 0:2] - obstacle_rows([exact])[0][None, :, 0:2]
    assert np.allclose(ob, wp[:, None, :], atol=1e-5)
    assert np.allclose([o["waypoint"][2:4] for o in obs], exact["waypoint"][2:4], atol=1e-6)
    assert np.allclose([o["lidar"] for o in obs], exact["lidar"], atol=1e-5)
    assert np.allclose([o["ego"] for o in obs], exact["ego"])


def test_heading_noise_turns_the_ego_frame():
    obs, _ = stationary_obs({"heading_noise_std": 0.02}, 400)
    exact = stationary_obs(None, 0)[0][0]
    bearing = np.array([math.atan2(o["waypoint"][1], o["waypoint"][0]) for o in obs])
    delta = math.atan2(exact["waypoint"][1], exact["waypoint"][0]) - bearing  # the drawn heading error
    assert delta.std() == pytest.approx(0.02, rel=0.08)
    rel = np.array([math.atan2(o["waypoint"][3], o["waypoint"][2]) for o in obs])
    assert np.allclose(rel, math.atan2(exact["waypoint"][3], exact["waypoint"][2]) - delta, atol=1e-5)
    dist = np.hypot(*np.array([o["waypoint"][:2] for o in obs], dtype=np.float64).T)
    assert np.allclose(dist, math.hypot(*exact["waypoint"][:2]), atol=1e-4)


# -------------------------------------------------------------------------------- actuation
def commands_applied(disturbances, actions, scenario=PROBE):
    env = make(disturbances, scenario=scenario)
    env.reset(seed=0)
    out = []
    for a in actions:
        env.step(np.asarray(a, dtype=np.float32))
        s = env.world.vehicles[0]
        out.append((s.v_cmd, s.gamma_cmd))
    return np.array(out), env


def test_actuator_delay_shifts_the_applied_command_by_k_steps():
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (30, 2)).astype(np.float32)
    want = np.array([action_to_command(float(a[0]), float(a[1]), VP) for a in actions])
    for k in (0, 1, 3):
        got, _ = commands_applied({"actuator_delay_steps": k} if k else None, actions)
        assert np.allclose(got[k:], want[: len(want) - k])
        assert np.array_equal(got[:k], np.zeros((k, 2)))


def test_steering_bias_and_gains_change_the_applied_command():
    actions = [[0.0, 0.2]] * 3
    v, g = action_to_command(0.0, 0.2, VP)
    got, _ = commands_applied({"steering_bias": 0.05}, actions)
    assert np.allclose(got, [(v, g + 0.05)] * 3)
    got, _ = commands_applied({"steering_gain": 0.5, "speed_gain": 1.2}, actions)
    assert np.allclose(got, [(1.2 * v, 0.5 * g)] * 3)


def test_action_noise_std_is_in_normalized_action_units():
    actions = [[0.0, 0.0]] * 600
    got, _ = commands_applied({"action_noise_std": 0.05}, actions)
    v0, _ = action_to_command(0.0, 0.0, VP)
    a_speed = (got[:, 0] - v0) / (0.5 * (VP.v_max - VP.v_min))
    a_steer = got[:, 1] / VP.gamma_max
    assert a_speed.std() == pytest.approx(0.05, rel=0.08) and a_steer.std() == pytest.approx(0.05, rel=0.08)


OPEN = {"start": [0.0, 0.0, 0.0], "waypoints": [[200.0, 0.0]], "time_limit": 300.0}


def turning_radius(disturbances, steer=0.6, steps=150):
    """Radius of the circle through the last positions of a vehicle driven at constant commands."""
    env = make(disturbances, scenario=OPEN)
    env.reset(seed=0)
    pts = []
    for _ in range(steps):
        env.step(np.array([-0.5, steer], dtype=np.float32))
        s = env.world.vehicles[0]
        pts.append((s.x, s.y))
    (ax, ay), (bx, by), (cx, cy) = pts[-60], pts[-30], pts[-1]
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    ux = ((ax**2 + ay**2) * (by - cy) + (bx**2 + by**2) * (cy - ay) + (cx**2 + cy**2) * (ay - by)) / d
    uy = ((ax**2 + ay**2) * (cx - bx) + (bx**2 + by**2) * (ax - cx) + (cx**2 + cy**2) * (bx - ax)) / d
    return math.hypot(ax - ux, ay - uy), env


def test_wheelbase_scale_changes_the_turning_radius_as_eq_7_says():
    gamma = 0.6 * VP.gamma_max
    nominal, _ = turning_radius(None)
    assert nominal == pytest.approx(VP.wheelbase / math.tan(gamma), rel=1e-6)
    scaled, env = turning_radius({"wheelbase_scale": 1.3})
    assert scaled == pytest.approx(1.3 * VP.wheelbase / math.tan(gamma), rel=1e-6)
    assert env.world.params.wheelbase == pytest.approx(1.3 * VP.wheelbase)


def test_model_mismatch_is_invisible_to_from_env():
    from baselines.classical import dwa
    from baselines.mca_analytic import MCAPolicy

    env = gym.make("MCAWaypoint-v0", disturbances={"wheelbase_scale": 1.3, "steering_gain": 0.8})
    env.reset(seed=0)
    assert env.unwrapped.world.params.wheelbase == pytest.approx(1.3 * VP.wheelbase)
    assert env.unwrapped.vehicle_params == VP
    assert MCAPolicy.from_env(env).params == VP
    assert dwa(env).params == VP


def test_factor_ranges_are_drawn_once_per_episode_within_them():
    env = make({"wheelbase_scale_range": [0.8, 1.2], "speed_gain_range": [0.9, 1.0]}, scenario=OPEN)
    scales = []
    for seed in range(20):
        env.reset(seed=seed)
        f = env._disturbance.factors
        assert 0.8 <= f["wheelbase_scale"] <= 1.2 and 0.9 <= f["speed_gain"] <= 1.0 and f["steering_gain"] == 1.0
        assert env.world.params.wheelbase == pytest.approx(f["wheelbase_scale"] * VP.wheelbase)
        scales.append(f["wheelbase_scale"])
    assert len(set(scales)) == 20 and min(scales) < 0.9 and max(scales) > 1.1
    env.reset(seed=3)
    first = env._disturbance.factors["wheelbase_scale"]
    env.reset(seed=3)
    assert env._disturbance.factors["wheelbase_scale"] == first


# --------------------------------------------------------------------------- leader link
def test_leader_link_delays_by_k_and_keeps_the_last_record_on_loss():
    rng = np.random.default_rng(0)
    link = LeaderLink(2, 0.0, rng, first=-1)
    assert [link.send(t) for t in range(5)] == [-1, -1, 0, 1, 2]
    lossy = LeaderLink(0, 1.0, rng, first=-1)
    assert [lossy.send(t) for t in range(3)] == [-1, -1, -1]
    half = LeaderLink(0, 0.5, np.random.default_rng(1), first=-1)
    got = [half.send(t) for t in range(2000)]
    fresh = np.mean([g == t for t, g in enumerate(got)])
    assert fresh == pytest.approx(0.5, abs=0.05)
    assert all(g <= t for t, g in enumerate(got))


# ------------------------------------------------------------------ registration and checkers
@pytest.mark.parametrize("fmt", ["dict", "flat"])
def test_noisy_variant_passes_the_gymnasium_checker(fmt):
    env = gym.make("MCAWaypointNoisy-v0", observation_format=fmt)
    assert env.unwrapped.disturbances == NOISY_WAYPOINT
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)


def test_vector_env_refuses_disturbances_and_the_noisy_id_vectorizes_by_sync():
    with pytest.raises(ValueError, match="disturbances are not supported by the native vector env"):
        gym.make_vec("MCAWaypoint-v0", num_envs=2, vectorization_mode="vector_entry_point",
                     disturbances={"lidar_noise_std": 0.1})
    vec = gym.make_vec("MCAWaypointNoisy-v0", num_envs=2)
    assert isinstance(vec, gym.vector.SyncVectorEnv)
    obs, _ = vec.reset(seed=0)
    assert obs["lidar"].shape == (2, 36)
    vec.close()


# ------------------------------------------------------------------------------- formation
def formation_rollout(disturbances, steps=40, seed=1_000_001, **kwargs):
    from mca_gym.envs import formation_v0

    env = formation_v0.parallel_env(disturbances=disturbances, **kwargs)
    obs, infos = env.reset(seed=seed, options={"layout_seed": seed})
    out = [(obs, infos)]
    rng = np.random.default_rng(0)
    for _ in range(steps):
        actions = {a: np.clip([0.2, 0.0] + rng.normal(0, 0.3, 2), -1, 1).astype(np.float32) for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(actions)
        out.append((obs, infos, rewards))
    return out, env


def observed_target_world(obs, info):
    """The follower's observed virtual target in the world frame, from its true pose."""
    x, y, theta = info["pose"]
    tx, ty = (float(v) for v in obs["target"][:2])
    return np.array([x + math.cos(theta) * tx - math.sin(theta) * ty, y + math.sin(theta) * tx + math.cos(theta) * ty])


def test_formation_all_off_is_identical_to_no_disturbances():
    a, env = formation_rollout({})
    assert env._disturbance is None
    assert data_equivalence(a, formation_rollout(None)[0], exact=True)


def test_formation_same_seed_same_noisy_episode():
    from mca_gym.disturbances import NOISY_FORMATION

    assert data_equivalence(formation_rollout(NOISY_FORMATION)[0], formation_rollout(NOISY_FORMATION)[0], exact=True)


def test_leader_state_delay_builds_the_followers_targets_from_the_leader_k_steps_ago():
    k = 3
    plain, _ = formation_rollout(None)
    late, _ = formation_rollout({"leader_state_delay_steps": k})
    for t in range(len(late)):
        obs, infos = late[t][0], late[t][1]
        for a in ("follower_0", "follower_1"):
            true_then = plain[max(t - k, 0)][1][a]["target"][:2]
            assert np.allclose(observed_target_world(obs[a], infos[a]), true_then, atol=1e-4)
            assert np.allclose(infos[a]["target"], plain[t][1][a]["target"])  # rewards and info: true targets
        # the vehicles drive alike: same actions, same world
        assert np.allclose(infos["follower_0"]["pose"], plain[t][1]["follower_0"]["pose"])


def test_leader_state_loss_keeps_the_last_target_received():
    plain, _ = formation_rollout(None)
    lost, _ = formation_rollout({"leader_state_loss": 1.0})
    first = plain[0][1]["follower_0"]["target"][:2]
    for obs, infos, *_ in lost:
        assert np.allclose(observed_target_world(obs["follower_0"], infos["follower_0"]), first, atol=1e-4)


def test_leader_link_is_refused_in_platoon_mode_and_factors_stay_off_the_policy():
    from baselines.mca_analytic import MCAFormationPolicy
    from mca_gym.envs import formation_v0

    with pytest.raises(ValueError, match="apply to mode='formation' only"):
        formation_v0.parallel_env(mode="platoon", disturbances={"leader_state_loss": 0.1})
    env = formation_v0.parallel_env(disturbances={"wheelbase_scale": 1.2})
    env.reset(seed=0)
    assert env.world.params.wheelbase == pytest.approx(1.2 * VP.wheelbase) and env.vehicle_params == VP
    assert MCAFormationPolicy.from_env(env).params == VP


def test_noisy_formation_passes_the_pettingzoo_parallel_api_test():
    from pettingzoo.test import parallel_api_test

    from mca_gym.disturbances import NOISY_FORMATION
    from mca_gym.envs import formation_noisy_v0

    env = formation_noisy_v0.parallel_env(observation_format="flat")
    assert env.disturbances == NOISY_FORMATION
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parallel_api_test(env, num_cycles=60)


def test_readme_table_lists_every_key_and_the_default_levels():
    import dataclasses
    from pathlib import Path

    from mca_gym.disturbances import NOISY_FORMATION

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    start = readme.index("### Disturbances")
    section = readme[start : readme.index("\n#", start + 1)]
    rows = [line.split("|")[1:-1] for line in section.splitlines() if line.startswith("| `")]
    listed = {}
    for cells in rows:
        for key in cells[0].replace("`", "").split(","):
            listed[key.strip()] = cells[3].strip()
    fields = {f.name: f.default for f in dataclasses.fields(Disturbances)}
    assert set(listed) == set(fields)
    for name, shown in listed.items():
        level = getattr(NOISY_FORMATION, name)
        if shown == "-":
            assert level is None
        elif isinstance(level, bool):
            assert shown == str(level).lower()
        else:
            assert float(shown) == level, name


def test_the_leaderboard_knows_the_noisy_variants_and_records_their_disturbances():
    from mca_gym.disturbances import NOISY_FORMATION
    from mca_gym.leaderboard.runners import FORMATION, WAYPOINT, runner_for

    assert runner_for("MCAWaypointNoisy-v0") is WAYPOINT and runner_for("formation_noisy_v0") is FORMATION
    assert WAYPOINT.describe("MCAWaypointNoisy-v0", "dict")["disturbances"] == NOISY_WAYPOINT.changed()
    assert FORMATION.describe("formation_noisy_v0", "dict")["disturbances"] == NOISY_FORMATION.changed()
    assert "disturbances" not in WAYPOINT.describe("MCAWaypoint-v0", "dict")  # undisturbed entries keep their form
