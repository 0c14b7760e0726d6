"""Formation front end (PettingZoo): official checkers, determinism, SuperSuit/SB3, shape switch, bad inputs."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)

from mca_gym.envs import formation_v0
from mca_gym.scenarios.formation import (
    FORMATION_DIFFICULTIES,
    generate_formation_scenario,
    load_formation_scenario,
    parse_formation_scenario,
)
from mca_gym.tasks.virtual_targets import formation_nodes
from mca_gym.tasks.formation import ReferencePath, default_k_r
from mca_gym.scenarios.generator import SUITES
from mca_gym.simulator.sensors import nearest_obstacles
from mca_gym.simulator.vehicle import VehicleParams

R_R = VehicleParams().radius
SCENARIO = {
    "start": [0.0, 0.0, 0.0],
    "waypoints": [[30.0, 0.0], [60.0, 0.0]],
    "obstacles": [{"center": [30.0, 14.0], "axes": [1.0, 1.0]}],
    "walls": [[[-30.0, -20.0], [80.0, -20.0]], [[-30.0, 20.0], [80.0, 20.0]]],
    "time_limit": 100.0,
}


def track(obs: dict, params: VehicleParams = VehicleParams(), lookahead: float = 2.0) -> np.ndarray:
    """A simple tracker of the virtual target (pure pursuit on a point ahead of it), for tests only."""
    x, y, c, s, v_T = (float(v) for v in obs["target"][:5])
    ax, ay = x + lookahead * c, y + lookahead * s
    kappa = 2.0 * ay / max(ax * ax + ay * ay, 1e-6)
    v = min(max(v_T * c + 0.5 * x, 0.0), params.v_max)
    return np.array([2.0 * v / params.v_max - 1.0, np.clip(math.atan(params.wheelbase * kappa) / params.gamma_max, -1, 1)],
                    dtype=np.float32)


def drive(env, seed=0, options=None, noise=0.0, max_steps=3000):
    """Run one episode with the tracker; returns the list of (obs, rewards, terms, truncs, infos)."""
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed, options=options)
    out = [(obs, None, None, None, infos)]
    for _ in range(max_steps):
        if not env.agents:
            break
        actions = {a: np.clip(track(obs[a]) + noise * rng.normal(size=2), -1, 1).astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(actions)
        out.append((obs, rew, term, trunc, infos))
    return out


# --------------------------------------------------------------------------- PettingZoo checks
def test_pettingzoo_api_test_flat_is_warning_free():
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        api_test(formation_v0.env(observation_format="flat"), num_cycles=60)


@pytest.mark.parametrize("kwargs", [{}, {"leader": "agent", "mode": "platoon"}])
def test_pettingzoo_api_test(kwargs):
    with warnings.catch_warnings():
        # Recommendations only: Dict observations, a "leader" named without a number, and a
        # learning leader whose observation differs from the followers'.
        warnings.filterwarnings("ignore", message="(Observation is not a NumPy array|Observations are different shapes"
                                "|Observation space for each agent|We recommend agents|Agents have different)")
        api_test(formation_v0.env(**kwargs), num_cycles=60)


@pytest.mark.parametrize("kwargs", [{}, {"observation_format": "flat", "n_followers": 3}, {"leader": "agent"}])
def test_pettingzoo_parallel_api_test(kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parallel_api_test(formation_v0.parallel_env(**kwargs), num_cycles=60)


def test_pettingzoo_seed_tests():
    seed_test(formation_v0.env, num_cycles=30)
    parallel_seed_test(formation_v0.parallel_env, num_cycles=30)


def test_pettingzoo_max_cycles_test():
    max_cycles_test(formation_v0)


def test_pettingzoo_render_test(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    render_test(formation_v0.env)


def test_rgb_array_shows_the_virtual_targets():
    env = formation_v0.parallel_env(render_mode="rgb_array")
    env.reset(seed=1)
    frame = env.render()
    assert frame.shape[2] == 3 and frame.dtype == np.uint8
    assert np.any(np.all(frame == (40, 150, 60), axis=-1))  # the targets' colour
    env.close()


# ------------------------------------------------------------------------------ determinism
def test_whole_episode_is_deterministic():
    runs = []
    for _ in range(2):
        env = formation_v0.parallel_env(difficulty="narrow")
        runs.append(drive(env, seed=5, noise=0.2))
    a, b = runs
    assert len(a) == len(b) > 100
    last = a[-1]
    assert all(last[2][k] or last[3][k] for k in last[2])  # a whole episode
    for step_a, step_b in zip(a, b):
        for part_a, part_b in zip(step_a, step_b):
            if part_a is None:
                continue
            for agent in part_a:
                va, vb = part_a[agent], part_b[agent]
                if isinstance(va, dict):
                    assert va.keys() == vb.keys()
                    for key in va:
                        if isinstance(va[key], dict):
                            assert va[key] == vb[key]
                        else:
                            np.testing.assert_array_equal(va[key], vb[key])
                else:
                    assert va == vb


def test_reset_seed_draws_layouts_from_the_suite_and_options_override():
    env = formation_v0.parallel_env(seed_set="validation")
    env.reset(seed=3)
    first = env.scenario
    assert first.leader.name.startswith("formation-narrow-")
    assert int(first.leader.name.rsplit("-", 1)[1]) in SUITES["validation"]
    env.reset(seed=3)
    assert env.scenario == first
    env.reset(options={"layout_seed": 17})
    assert env.scenario == generate_formation_scenario(17, "narrow")
    env.reset(options={"scenario": SCENARIO})
    assert env.scenario.leader.waypoints[-1][:2] == (60.0, 0.0)


# ----------------------------------------------------------------------------- SuperSuit/SB3
def test_supersuit_route_trains_a_shared_ppo_policy():
    import supersuit as ss
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    env = formation_v0.parallel_env(observation_format="flat", difficulty="open", max_cycles=64)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vec = ss.concat_vec_envs_v1(vec, 1, num_cpus=0, base_class="stable_baselines3")
        assert vec.num_envs == 2  # one shared policy acts for both followers
        set_random_seed(0)  # SuperSuit's SB3 wrapper has no seed(): seed torch here, not through PPO
        model = PPO("MlpPolicy", vec, n_steps=64, batch_size=64, n_epochs=1, device="cpu", verbose=0)
        model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    action, _ = model.predict(vec.reset(), deterministic=True)
    assert action.shape == (2, 2)
    vec.close()


# ---------------------------------------------------------------------------- shape switching
def _targets(infos):
    return {a: info["target"] for a, info in infos.items()}


def test_narrow_passage_switches_triangle_line_triangle_with_continuous_targets():
    env = formation_v0.parallel_env(difficulty="narrow")
    steps = drive(env, seed=2)
    task = env.formation_task
    shapes = [s[4]["follower_0"]["formation"] for s in steps]
    compressed = [shapes[0]] + [b for a, b in zip(shapes, shapes[1:]) if a != b]
    assert compressed == ["triangle", "line", "triangle"]
    assert [(e.former, e.new) for e in task.switches] == [("triangle", "line"), ("line", "triangle")]
    final = steps[-1]
    assert all(final[2].values()) and final[4]["follower_0"]["is_success"]
    assert not any(i["collision"] for s in steps[1:] for i in s[4].values())
    # Where the passage is, the triangle does not fit but a column does (Fig. 15).
    ob = env.scenario.leader.obstacles
    gap = math.dist(ob[0].center, ob[1].center) - ob[0].axes[1] - ob[1].axes[1]
    assert 2 * R_R < gap < 2 * (4.0 + R_R)
    # The switch to the line happens before the leader reaches the passage, and the switch back
    # only after the last follower has passed it.
    mid = np.mean([o.center for o in ob], axis=0)
    path = task.path
    s_mid = path.s[int(np.argmin(np.hypot(path.x - mid[0], path.y - mid[1])))]
    t_line, t_back = task.switches[0].time, task.switches[1].time
    by_time = {round(s[4]["follower_0"]["time"], 6): s[4] for s in steps}
    lead_at_line = by_time[round(t_line, 6)]["follower_0"]["leader_pose"]
    k_lead = int(np.argmin(np.hypot(path.x - lead_at_line[0], path.y - lead_at_line[1])))
    assert path.s[k_lead] < s_mid - 4.0
    for info in by_time[round(t_back, 6)].values():
        k = int(np.argmin(np.hypot(path.x - info["pose"][0], path.y - info["pose"][1])))
        assert path.s[k] > s_mid + 3.0
    # Continuity: per step, a target moves by no more than the leader's motion explains.
    k_r, T = task.k_r, env.control_period
    e_f = np.abs(env.scenario.nodes("line") - env.scenario.nodes("triangle"))
    worst = 0.0
    for (_, _, _, _, before), (_, _, _, _, after) in zip(steps[1:-1], steps[2:]):
        for k, agent in enumerate(env.followers):
            b, a = before[agent], after[agent]
            d_lead = math.dist(a["leader_pose"][:2], b["leader_pose"][:2])
            d_theta = abs(math.remainder(a["leader_pose"][2] - b["leader_pose"][2], 2 * math.pi))
            d_node = np.abs(a["node"] - b["node"])
            assert np.all(d_node <= k_r * e_f[k] * 2.0 * T + 1e-9)  # dtau <= v_max T / v_ref = 2 T
            explained = d_lead + float(np.hypot(*d_node)) + d_theta * float(np.hypot(*a["node"]))
            jump = math.dist(a["target"][:2], b["target"][:2])
            assert jump <= explained + 1e-9
            worst = max(worst, jump)
    assert worst < 0.5  # nothing like a node jump (metres)


def test_new_targets_stay_ahead_and_within_v_max_on_a_straight_path():
    """Sec. IV: a follower must never drive back to a new target, so no target moves backwards;
    and no target outruns v_max, longitudinal and lateral motion together (the rear node of
    line -> triangle moved at 2.15 m/s when only the longitudinal node speed was bounded)."""
    scenario = {
        "start": [0.0, 0.0, 0.0],
        "waypoints": [[90.0, 0.0], [120.0, 0.0]],
        "obstacles": [{"center": [50.0, 4.6], "axes": [4.0, 1.5]}, {"center": [50.0, -4.6], "axes": [4.0, 1.5]}],
        "time_limit": 200.0,
    }
    env = formation_v0.parallel_env(scenario=scenario)
    steps = drive(env)
    assert [(e.former, e.new) for e in env.formation_task.switches] == [("triangle", "line"), ("line", "triangle")]
    assert steps[-1][4]["follower_0"]["is_success"]
    fastest = 0.0
    for (_, _, _, _, before), (_, _, _, _, after) in zip(steps[1:-1], steps[2:]):
        for agent in env.followers:
            forward = after[agent]["target"][0] - before[agent]["target"][0]  # the path runs along +x
            assert forward >= -1e-9, (after[agent]["time"], forward)
            speed = math.dist(after[agent]["target"][:2], before[agent]["target"][:2]) / env.control_period
            fastest = max(fastest, speed)
    assert 1.9 < fastest <= env.vehicle_params.v_max + 1e-9  # the bound is reached, not exceeded


def test_default_k_r_bounds_the_node_speed_in_both_axes_by_hand():
    """At cruise v = 1 m/s, a node switching by e = (e_h, e_l) moves at (v + g e_h, g e_l),
    g = k_r exp(-k_r (t - t_r)). Triangle <-> line: the binding node is the rear one going
    (-10, 0) -> (-5, -4), e = (5, -4): |(1 + 5 k, -4 k)| = 2 gives 41 k^2 + 10 k - 3 = 0,
    k = (sqrt(148) - 5) / 41 = 0.17477 1/s (the other bounds: 1 / 5 for the node sliding back,
    sqrt(48) / 16 for a purely lateral move)."""
    shapes = [formation_nodes("triangle", 2), formation_nodes("line", 2)]
    k_r = default_k_r(shapes, leader_speed=1.0, v_max=2.0)
    assert k_r == pytest.approx((math.sqrt(148.0) - 5.0) / 41.0, rel=1e-12)
    fastest = 0.0
    for a in shapes:
        for b in shapes:
            for e_h, e_l in b - a:
                for g in np.linspace(0.0, k_r, 11):
                    assert 1.0 + g * e_h >= 0.0  # never backwards over the ground
                    fastest = max(fastest, math.hypot(1.0 + g * e_h, g * e_l))
    assert fastest == pytest.approx(2.0, rel=1e-12)
    # With room to spare the cap K_R_DEFAULT = 0.2 applies; v_max <= leader_speed leaves the
    # backward bound alone (1 / 5 here, from the node sliding back by 5 m).
    assert default_k_r(shapes, leader_speed=1.0, v_max=3.0) == pytest.approx(0.2)
    assert default_k_r(shapes, leader_speed=1.0, v_max=1.0) == pytest.approx(0.2)
    assert default_k_r(shapes, leader_speed=0.5, v_max=1.0) == pytest.approx(0.5 * k_r, rel=1e-12)  # speeds halved


def test_no_switch_where_the_triangle_fits():
    env = formation_v0.parallel_env(difficulty="obstacles")
    steps = drive(env, seed=4)
    assert {i["formation"] for s in steps for i in s[4].values()} == {"triangle"}
    assert steps[-1][4]["follower_0"]["is_success"]


def test_no_switch_for_an_obstacle_past_the_final_waypoint():
    """The passage look-ahead covers the real path only, not its straight extension past the
    final waypoint (15 of the first 100 validation "obstacles" layouts switched near their end)."""
    scenario = dict(SCENARIO, waypoints=[[20.0, 0.0]], obstacles=[{"center": [23.0, 4.5], "axes": [1.0, 1.0]}])
    env = formation_v0.parallel_env(scenario=scenario)
    steps = drive(env)
    assert steps[-1][4]["follower_0"]["is_success"]
    task = env.formation_task
    assert task.switches == []
    # The extension is blocked for the triangle (3.5 m free on its left, 4 + R_R + 0.5 needed),
    # well inside the 20 m look-ahead of the leader's whole run; the real path is not.
    path = task.path
    blocked = np.flatnonzero(np.diff(task._blocked_count) > 0)
    assert len(blocked) and path.s[blocked].min() > path.s_end


# ------------------------------------------------------------------------------ observations
def test_observation_at_reset_and_info_keys():
    env = formation_v0.parallel_env(difficulty="obstacles", n_followers=3)
    obs, infos = env.reset(seed=11)
    assert env.agents == ["follower_0", "follower_1", "follower_2"]
    keys = {"pose", "speed", "steering", "collision", "clearance", "formation_error", "target", "time", "cost",
            "formation", "node", "leader_pose", "is_success", "waypoint_index"}
    for k, agent in enumerate(env.agents):
        o, info = obs[agent], infos[agent]
        assert keys <= set(info)
        assert env.observation_space(agent).contains(o)
        np.testing.assert_allclose(o["target"][:4], [0.0, 0.0, 1.0, 0.0], atol=1e-5)  # started on its node
        assert info["formation_error"] == pytest.approx(0.0, abs=1e-9)
        np.testing.assert_allclose(info["node"], env.scenario.nodes("triangle")[k])
        # neighbours: the leader first, then the other followers in label order
        v = env.world.vehicles[k + 1]
        others = [u for i, u in enumerate(env.world.vehicles) if i != k + 1]
        c, s = math.cos(v.theta), math.sin(v.theta)
        expected = [(c * (u.x - v.x) + s * (u.y - v.y), -s * (u.x - v.x) + c * (u.y - v.y)) for u in others]
        np.testing.assert_allclose(o["neighbours"][:, :2], expected, atol=1e-4)
        # obstacles: the map sensor's K nearest, in its order
        idx = nearest_obstacles(env.world, v.x, v.y, env.sensor_config.n_obstacles)
        rel = env.world.obstacle_centers[idx] - (v.x, v.y)
        np.testing.assert_allclose(o["obstacles"][: len(idx), 0], c * rel[:, 0] + s * rel[:, 1], rtol=1e-5, atol=1e-3)
        assert o["obstacle_mask"].sum() == len(idx)
    # the lidar sees the other vehicles: follower_0's ray toward the leader ends near R_R short of it
    o, v = obs["follower_0"], env.world.vehicles[1]
    lead = env.world.vehicles[0]
    bearing = math.atan2(lead.y - v.y, lead.x - v.x) - v.theta
    rays = env.lidar.relative_angles
    ray = int(np.argmin(np.abs(np.remainder(rays - bearing + math.pi, 2 * math.pi) - math.pi)))
    assert o["lidar"][ray] < math.dist((lead.x, lead.y), (v.x, v.y)) - R_R + 0.3


def test_observation_has_the_label_and_the_target_velocity_with_the_node_motion():
    """``label`` is the one-hot of the follower's own slot; ``target_velocity`` is d/dt of the
    target's position (eq. 15), which during a shape switch includes the node's motion of eq.
    20-21 that v_T and theta_T (eq. 16-17) leave out."""
    env = formation_v0.parallel_env(difficulty="narrow", n_followers=3)
    steps = drive(env, seed=2, max_steps=700)
    assert env.formation_task.switches  # the record holds a shape switch
    T = env.control_period
    switch_times = [e.time for e in env.formation_task.switches]
    worst, node_motion = 0.0, 0.0
    for (_, _, _, _, before), (obs, _, _, _, now), (_, _, _, _, after) in zip(steps[1:], steps[2:], steps[3:]):
        at_switch = any(abs(now["follower_0"]["time"] - t) < 1.5 * T for t in switch_times)  # the rate jumps there
        for k, agent in enumerate(env.followers):
            o = obs[agent]
            np.testing.assert_array_equal(o["label"], np.eye(3)[k])
            th = now[agent]["pose"][2]
            c, s = math.cos(th), math.sin(th)
            world = np.array([c * o["target_velocity"][0] - s * o["target_velocity"][1],
                              s * o["target_velocity"][0] + c * o["target_velocity"][1]])
            central = (after[agent]["target"][:2] - before[agent]["target"][:2]) / (2.0 * T)
            if not at_switch:
                worst = max(worst, float(np.abs(world - central).max()))
            theta_T, v_T = now[agent]["target"][2:4]
            node_motion = max(node_motion, float(np.hypot(*(world - v_T * np.array([math.cos(theta_T), math.sin(theta_T)])))))
    assert worst < 0.03  # m/s: the central difference's own error (0.022 while the leader accelerates)
    assert node_motion > 0.5  # m/s: what eq. 16-17 miss during the switch
    # Platoon: the path point moves at v_T along the path's heading.
    env = formation_v0.parallel_env(mode="platoon", difficulty="open")
    obs, _ = env.reset(seed=6)
    for _ in range(30):
        obs, *_ , infos = env.step({a: track(obs[a]) for a in env.agents})
    for agent in env.agents:
        x_T, y_T, theta_T, v_T = infos[agent]["target"]
        th = infos[agent]["pose"][2]
        expected = v_T * np.array([math.cos(theta_T - th), math.sin(theta_T - th)])
        np.testing.assert_allclose(obs[agent]["target_velocity"], expected, atol=1e-5)


def test_flat_observation_unflattens_to_the_dict():
    kwargs = {"difficulty": "narrow"}
    flat_env = formation_v0.parallel_env(observation_format="flat", **kwargs)
    dict_env = formation_v0.parallel_env(**kwargs)
    fo, _ = flat_env.reset(seed=8)
    do, _ = dict_env.reset(seed=8)
    for agent in fo:
        named = flat_env.follower_layout.unflatten(fo[agent])
        for key in do[agent]:
            np.testing.assert_array_equal(named[key], do[agent][key])


def test_reward_terms_and_cost():
    env = formation_v0.parallel_env(scenario=SCENARIO, reward_weights={"collision": -5.0}, safety_margin=100.0)
    obs, _ = env.reset(seed=0)
    obs, rew, term, trunc, infos = env.step({a: track(obs[a]) for a in env.agents})
    w = env.reward_weights
    for agent, info in infos.items():
        terms = info["reward_terms"]
        assert set(terms) == {"progress", "formation_error", "heading", "success", "collision", "steering_rate",
                              "acceleration", "alive"}
        assert terms["alive"] == 1.0 and w.alive == 0.0  # the survival bonus is off by default
        assert rew[agent] == pytest.approx(sum(getattr(w, k) * v for k, v in terms.items()))
        assert terms["formation_error"] == pytest.approx(info["formation_error"])
        assert info["cost"] == 1.0  # every clearance is below the 100 m safety margin
    assert w.collision == -5.0
    bonus = formation_v0.parallel_env(scenario=SCENARIO, reward_weights={"collision": -5.0, "alive": 0.25}, safety_margin=100.0)
    obs, _ = bonus.reset(seed=0)
    _, rew_bonus, *_ = bonus.step({a: track(obs[a]) for a in bonus.agents})
    for agent in rew:  # same first step, the bonus added on top
        assert rew_bonus[agent] == pytest.approx(rew[agent] + 0.25)


# -------------------------------------------------------------------------- leaders and modes
class ConstantPolicy:
    """A stub with SB3's predict signature that records what it sees."""

    def __init__(self, action=(0.0, 0.2)):
        self.calls = []
        self.action = np.array(action, dtype=np.float32)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.calls.append((observation, state, np.asarray(episode_start).tolist()))
        return self.action.copy(), ("state", len(self.calls))


def test_leader_policy_gets_the_waypoint_observation_and_drives_the_leader():
    policy = ConstantPolicy()
    env = formation_v0.parallel_env(leader_policy=policy, scenario=SCENARIO)
    assert env.leader_mode == "policy" and "leader" not in env.possible_agents
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        obs, *_ = env.step({a: track(obs[a]) for a in env.agents})
    first_obs, first_state, first_start = policy.calls[0]
    assert set(first_obs) == {"ego", "waypoint", "next_waypoint", "is_final", "obstacles", "obstacle_mask", "lidar"}
    assert first_state is None and first_start == [True]
    assert policy.calls[1][1] == ("state", 1) and policy.calls[1][2] == [False]
    lead = env.world.vehicles[0]
    assert lead.v == pytest.approx(1.0) and lead.gamma == pytest.approx(0.1)  # action (0, 0.2) -> 1 m/s, 0.1 rad
    # Full throttle is capped at leader_speed_limit (default 1.25 leader_speed).
    env = formation_v0.parallel_env(leader_policy=ConstantPolicy((1.0, 0.0)), scenario=SCENARIO)
    env.reset(seed=0)
    for _ in range(30):
        env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert env.world.vehicles[0].v == pytest.approx(1.25)


def test_learning_leader_is_an_agent():
    env = formation_v0.parallel_env(leader="agent", observation_format="flat")
    obs, infos = env.reset(seed=0)
    assert env.agents[0] == "leader"
    assert env.observation_space("leader").shape == (env.leader_layout.size,)
    obs, rew, *_ , infos = env.step({a: np.array([0.5, 0.0], np.float32) for a in env.agents})
    assert set(infos["leader"]["reward_terms"]) == {"progress", "waypoint", "success", "collision", "steering_rate",
                                                   "acceleration", "time"}
    assert env.world.vehicles[0].v > 0.0


@pytest.mark.parametrize("reference", ["predecessor", "leader"])
def test_platoon_targets_lie_on_the_leaders_path_at_the_curvilinear_distance(reference):
    env = formation_v0.parallel_env(mode="platoon", difficulty="open", n_followers=3,
                                    task={"platoon_reference": reference})
    steps = drive(env, seed=6, max_steps=900)
    info = steps[-1][4]
    assert {i["formation"] for i in info.values()} == {"platoon"}
    trail = np.array(env.world.trails[0])
    seg = np.hypot(*np.diff(trail, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    for k, agent in enumerate(env.followers):
        x_T, y_T = info[agent]["target"][:2]
        j = int(np.argmin(np.hypot(trail[:, 0] - x_T, trail[:, 1] - y_T)))
        assert math.hypot(trail[j, 0] - x_T, trail[j, 1] - y_T) < 0.05  # on the leader's own trajectory
        behind = arc[-1] - arc[j]
        if reference == "leader":
            assert behind == pytest.approx(5.0 * (k + 1), abs=0.15)
        else:
            assert behind >= 5.0 * (k + 1) - 0.5
            assert -info[agent]["node"][0] == pytest.approx(behind, abs=0.15)


def test_more_followers_keep_their_labels_and_nodes():
    env = formation_v0.parallel_env(n_followers=5, difficulty="narrow")
    steps = drive(env, seed=1, max_steps=400)
    assert env.possible_agents == [f"follower_{k}" for k in range(5)]
    _, infos = env.reset(seed=1)
    assert [tuple(infos[a]["node"]) for a in env.agents] == [tuple(n) for n in env.scenario.nodes("triangle")]
    assert not any(i["collision"] for s in steps[1:] for i in s[4].values())


# ----------------------------------------------------------------------------- scenario schema
def test_scenario_round_trip_and_defaults():
    sc = parse_formation_scenario(SCENARIO, n_followers=2, vehicle_radius=R_R)
    assert sc.n_followers == 2 and sc.formation == "triangle" and sc.narrow_formation == "line"
    assert parse_formation_scenario(sc.to_dict(), vehicle_radius=R_R) == sc
    custom = dict(SCENARIO, formations={"wedge": [[-6, 3], [-6, -3]], "column": [[-6, 0], [-12, 0]]},
                  formation="wedge", narrow_formation="column", follower_starts=[[-6, 3, 0], [-6, -3, 0]])
    sc = load_formation_scenario(custom, 2, R_R)
    assert sc.formation_names == ("wedge", "column")
    np.testing.assert_array_equal(sc.nodes("column"), [[-6, 0], [-12, 0]])
    env = formation_v0.parallel_env(scenario=custom)
    _, infos = env.reset(seed=0)
    assert infos["follower_0"]["formation"] == "wedge"


@pytest.mark.parametrize("difficulty", FORMATION_DIFFICULTIES)
def test_generator_is_seeded_and_valid(difficulty):
    for seed in (0, SUITES["test"][0]):
        a = generate_formation_scenario(seed, difficulty, n_followers=3)
        assert a == generate_formation_scenario(seed, difficulty, n_followers=3)
        assert parse_formation_scenario(a.to_dict(), n_followers=3, vehicle_radius=R_R) == a
    assert generate_formation_scenario(1, difficulty) != generate_formation_scenario(2, difficulty)


def test_reference_path_look_ahead_is_continuous_in_arc_length():
    """point_at interpolates between samples and locate projects onto the segments, so both are
    continuous (a sample index moves in 0.25 m steps)."""
    path = ReferencePath((0.0, 0.0), 0.0, np.array([[20.0, 0.0], [20.0, 20.0]]), 10.0, 5.0)
    assert path.point_at(3.1) == pytest.approx((3.1, 0.0), abs=1e-12)  # on the first leg, between samples
    assert path.point_at(-2.05) == pytest.approx((-2.05, 0.0), abs=1e-12)  # on the extension behind the start
    # On the corner arc (centre (10, 10), radius 10, from s = 10): on the circle, not on a chord,
    # at the angle phi (s sums the chords between samples: 1 - 0.025^2 / 24 of the arc length).
    for phi in (0.13, 0.71, 1.3):
        x, y = path.point_at(10.0 + 10.0 * phi)
        assert math.hypot(x - 10.0, y - 10.0) == pytest.approx(10.0, abs=1e-9)
        assert math.hypot(x - 10.0 - 10.0 * math.sin(phi), y - 10.0 + 10.0 * math.cos(phi)) < 5e-4
    # Beyond the ends: the ends (the extension past the final waypoint runs 10 m along +y).
    assert path.point_at(1e3) == pytest.approx((20.0, 30.0), abs=1e-9)
    assert path.point_at(-1e3) == pytest.approx((-5.0, 0.0), abs=1e-9)
    # locate inverts point_at everywhere, and reads the arc length of a point off the path: on
    # the straight at its abscissa, on the arc at its angle about the centre (10, 10).
    hint = 0
    for s in np.linspace(-4.9, path.s_end + 9.9, 777):
        x, y = path.point_at(float(s))
        hint = path.project(x, y, hint)
        assert path.locate(x, y, hint) == pytest.approx(s, abs=1e-9)
    assert path.locate(3.1, 1.0, path.project(3.1, 1.0, 0)) == pytest.approx(3.1, abs=1e-12)

    def at_angle(r: float) -> float:
        x, y = 10.0 + r * math.sin(0.4), 10.0 - r * math.cos(0.4)
        return path.locate(x, y, path.project(x, y, 0))

    assert at_angle(10.0) == pytest.approx(10.0 + 10.0 * 0.4, abs=2e-4)
    assert at_angle(9.0) == pytest.approx(at_angle(10.0), abs=1e-9)
    assert at_angle(11.5) == pytest.approx(at_angle(10.0), abs=1e-9)


def test_scripted_leader_steers_smoothly_and_targets_do_not_spike():
    """The scripted leader aims at a point interpolated along its path: aiming at path samples
    made its steering a staircase (a step every 2-3 control periods), and the one-step change
    of c_L in eq. 19 made every target's omega_T and c_T spike (c_T -0.14 and +0.01 1/m on
    consecutive steps in a 10 m turn, for a node 5 m behind)."""
    turn = 0.6
    scenario = dict(SCENARIO, waypoints=[[25.0, 0.0], [25.0 + 60.0 * math.cos(turn), 60.0 * math.sin(turn)]],
                    obstacles=[], walls=[], narrow_formation=None)
    env = formation_v0.parallel_env(scenario=scenario)
    env.reset(seed=0)
    task, lead = env.formation_task, env.world.vehicles[0]
    stand = {a: np.array([-1.0, 0.0], np.float32) for a in env.agents}  # the followers stay put
    gamma, c_T, omega_T = [], [], []
    for _ in range(450):
        env.step(stand)
        if lead.v > 0.95 * env.task_config.leader_speed:  # at cruise
            gamma.append(lead.gamma)
            c_T.append(task.targets[:, 5].copy())
            omega_T.append(task.targets[:, 4].copy())
    turning = np.abs(np.array(gamma)) > 0.02
    assert turning.sum() > 50  # the turn is in the record
    d_gamma = np.diff(gamma)[turning[1:]]
    # No stair (a step of ~5e-3 rad every 2-3 periods, nothing between): the steering's change
    # per step itself changes little from step to step.
    assert np.abs(np.diff(d_gamma)).max() < 1e-3  # rad per step^2
    # No spikes: c_T and omega_T change by no more than they did the step before, give or take
    # 0.02 (where the turn begins and ends they change steadily, by up to 0.03 per step).
    assert np.abs(np.diff(c_T, 2, axis=0)).max() < 0.02  # 1/m per step^2
    assert np.abs(np.diff(omega_T, 2, axis=0)).max() < 0.02  # rad/s per step^2


def test_reference_path_rounds_corners():
    path = ReferencePath((0.0, 0.0), 0.0, np.array([[20.0, 0.0], [20.0, 20.0]]), 10.0, 5.0)
    assert path.s[path.start_index] == 0.0 and path.s[0] == pytest.approx(-5.0, abs=1e-9)
    assert np.max(np.abs(path.kappa)) == pytest.approx(0.1)
    assert path.s_end == pytest.approx(20.0 + 20.0 - 2 * 10.0 + 10.0 * math.pi / 2, rel=1e-3)
    assert np.max(np.hypot(np.diff(path.x), np.diff(path.y))) <= 0.25 + 1e-9


# ---------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_follower": 2}, "unknown argument"),
        ({"n_followers": 0}, "n_followers"),
        ({"n_followers": 1.5}, "n_followers"),
        ({"n_followers": True}, "n_followers"),
        ({"mode": "swarm"}, "mode"),
        ({"difficulty": "cluttered"}, "difficulty"),
        ({"leader": "agent", "leader_policy": ConstantPolicy()}, "leader_policy"),
        ({"leader_policy": object()}, "predict"),
        ({"task": {"k_rr": 0.1}}, "k_rr"),
        ({"task": {"platoon_reference": "me"}}, "platoon_reference"),
        ({"reward_weights": {"tracking": 1.0}}, "tracking"),
        ({"max_cycles": 0}, "max_cycles"),
        ({"scenario": dict(SCENARIO, formation_name="x")}, "formation_name"),
        ({"scenario": dict(SCENARIO, formations={"a": [[-5, 0]]})}, "expected 2"),
        ({"scenario": dict(SCENARIO, formations={"a": [[-5, 0], [-5, 1]]})}, "vehicle diameter"),
        ({"scenario": dict(SCENARIO, formation="star")}, "formation"),
        ({"scenario": dict(SCENARIO, follower_starts=[[30, 14, 0], [-5, -4, 0]])}, r"follower_starts\[0\]"),
        ({"scenario": dict(SCENARIO, follower_starts=[[-5, 4, 0]])}, "follower_starts"),
        ({"scenario": dict(SCENARIO, start=[0, float("nan"), 0])}, "start"),
    ],
)
def test_bad_construction_raises_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        formation_v0.parallel_env(**kwargs)


def test_bad_steps_and_resets_raise_and_leave_the_env_usable():
    env = formation_v0.parallel_env(scenario=SCENARIO)
    obs, _ = env.reset(seed=0)
    good = {a: np.zeros(2, np.float32) for a in env.agents}
    bad_cases = [
        (dict(good, follower_0=np.array([np.nan, 0.0])), "follower_0.*finite"),
        (dict(good, follower_1=np.zeros(3)), "follower_1.*shape"),
        ({"follower_0": np.zeros(2)}, "missing.*follower_1"),
        (dict(good, follower_7=np.zeros(2)), "follower_7"),
        ([np.zeros(2), np.zeros(2)], "dict"),
    ]
    for actions, match in bad_cases:
        before = (env.world.time, [(v.x, v.y, v.v) for v in env.world.vehicles])
        with pytest.raises(ValueError, match=match):
            env.step(actions)
        assert (env.world.time, [(v.x, v.y, v.v) for v in env.world.vehicles]) == before
    for options, match in [({"layout_sed": 1}, "layout_sed"), ({"layout_seed": -1}, "layout_seed"),
                           ({"scenario": {"start": [0, 0, 0]}}, "waypoints")]:
        with pytest.raises(ValueError, match=match):
            env.reset(options=options)
    obs, _ = env.reset(seed=0)
    obs, rew, term, trunc, infos = env.step(good)
    assert env.world.time == pytest.approx(0.1) and not any(term.values())
    # the AEC form too: a bad action raises and the same agent may act again
    aec = formation_v0.env(scenario=SCENARIO)
    aec.reset(seed=0)
    aec.step(np.zeros(2, np.float32))
    with pytest.raises(ValueError, match="finite"):
        aec.step(np.array([np.inf, 0.0], np.float32))
    aec.step(np.zeros(2, np.float32))
    assert aec.unwrapped.world.time == pytest.approx(0.1)


def test_episode_end_on_collision_and_time_limit():
    env = formation_v0.parallel_env(scenario=dict(SCENARIO, time_limit=0.5))
    env.reset(seed=0)
    for _ in range(5):
        _, _, term, trunc, _ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert all(trunc.values()) and not any(term.values()) and env.agents == []
    # Drive follower_0 into follower_1 (both start 8 m apart, abeam): everybody terminates.
    env = formation_v0.parallel_env(scenario=SCENARIO)
    env.reset(seed=0)
    for _ in range(100):
        _, _, term, _, infos = env.step({"follower_0": np.array([0.0, -1.0], np.float32),
                                         "follower_1": np.array([0.0, 1.0], np.float32)})
        if not env.agents:
            break
    assert all(term.values()) and any(i["collision"] for i in infos.values())
    assert not infos["follower_0"]["is_success"]
