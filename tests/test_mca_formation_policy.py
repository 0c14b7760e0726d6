"""Tests of the analytic formation MCA (baselines.mca_analytic.formation_policy)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import mca_gym  # noqa: F401  (registers the Gymnasium envs)
from baselines.mca_analytic.formation_policy import (
    STATE_SIZE,
    FormationConfig,
    MCAFormationPolicy,
    advance_on_arc,
)
from mca_gym.envs import formation_v0
from mca_gym.simulator.vehicle import VehicleParams

R_R = VehicleParams().radius
WALLS = [[[-40.0, -30.0], [170.0, -30.0]], [[170.0, -30.0], [170.0, 90.0]],
         [[170.0, 90.0], [-40.0, 90.0]], [[-40.0, 90.0], [-40.0, -30.0]]]
STRAIGHT = {"start": [0.0, 0.0, 0.0], "waypoints": [[60.0, 0.0], [150.0, 0.0]], "walls": WALLS,
            "time_limit": 200.0, "narrow_formation": None}
"""A straight road; the default triangle (nodes (-5, +-4)) and no shape switching."""
TURN = 0.6
TURN_THEN_STRAIGHT = dict(STRAIGHT, waypoints=[[25.0, 0.0], [25.0 + 80.0 * math.cos(TURN), 80.0 * math.sin(TURN)]])
"""A 34 deg turn of the leader 25 m after the start (rounded by a 10 m arc), then 80 m straight."""


def run(env, seed=0, options=None, config=None, max_steps=None):
    """Play an episode with one policy per follower (state passed back); per-step records."""
    agents = list(env.possible_agents)
    policies = {a: MCAFormationPolicy.from_env(env, config) for a in agents}
    states = dict.fromkeys(agents)
    obs, infos = env.reset(seed=seed, options=options)
    rec = {"error": [], "steering": [[infos[a]["steering"] for a in agents]], "speed": [], "pose": [],
           "leader": [], "time": [], "shape": [infos[agents[0]]["formation"]], "mode": [], "target_speed": []}
    collided = success = False
    first = True
    while env.agents and (max_steps is None or len(rec["time"]) < max_steps):
        actions, modes = {}, []
        for a in env.agents:
            actions[a], states[a] = policies[a].predict(obs[a], state=states[a], episode_start=np.array([first]))
            modes.append(policies[a].last_modes[0])
        first = False
        obs, _, terms, _, infos = env.step(actions)
        rec["error"].append([infos[a]["formation_error"] for a in agents])
        rec["steering"].append([infos[a]["steering"] for a in agents])
        rec["speed"].append([infos[a]["speed"] for a in agents])
        rec["target_speed"].append([infos[a]["target"][3] for a in agents])
        rec["pose"].append([infos[a]["pose"] for a in agents])
        rec["leader"].append(infos[agents[0]]["leader_pose"])
        rec["time"].append(infos[agents[0]]["time"])
        rec["shape"].append(infos[agents[0]]["formation"])
        rec["mode"].append(modes)
        success = bool(infos[agents[0]]["is_success"])
        collided = collided or (any(terms.values()) and not success)
    out = {k: np.array(v) for k, v in rec.items() if k not in ("shape", "mode")}
    out["shape"], out["mode"], out["collided"], out["success"] = rec["shape"], rec["mode"], collided, success
    out["steering_rate"] = np.diff(out["steering"], axis=0) / env.control_period
    vehicles = np.concatenate([out["leader"][:, None, :2], out["pose"][:, :, :2]], axis=1)
    gaps = vehicles[:, :, None, :] - vehicles[:, None, :, :]
    dist = np.hypot(gaps[..., 0], gaps[..., 1])
    n = vehicles.shape[1]
    out["min_separation"] = float(dist[:, np.triu_indices(n, 1)[0], np.triu_indices(n, 1)[1]].min())
    return out


def sequence(shapes):
    """Consecutive duplicates collapsed."""
    return [s for k, s in enumerate(shapes) if k == 0 or s != shapes[k - 1]]


# ------------------------------------------------------------------------------ interface
def test_from_env_reads_parallel_and_aec_envs_and_rejects_others():
    par = formation_v0.parallel_env(n_followers=3, vehicle={"v_max": 3.0})
    aec = formation_v0.env(n_followers=3, vehicle={"v_max": 3.0})
    p1, p2 = MCAFormationPolicy.from_env(par), MCAFormationPolicy.from_env(aec)
    assert p1.params == p2.params == par.vehicle_params and p1.params.v_max == 3.0
    assert p1.layout == p2.layout == par.follower_layout
    assert p1.config.mca.control_period == par.control_period
    assert p1.formation_mode and not MCAFormationPolicy.from_env(formation_v0.parallel_env(mode="platoon")).formation_mode
    with pytest.raises(ValueError, match="formation env"):
        MCAFormationPolicy.from_env(gym.make("MCAWaypoint-v0"))
    with pytest.raises(ValueError, match="positive"):
        FormationConfig(lead=0.0)


def test_predict_single_batched_dict_flat_agree():
    envs = {fmt: formation_v0.parallel_env(observation_format=fmt) for fmt in ("dict", "flat")}
    obs = {fmt: env.reset(seed=3, options={"layout_seed": 3})[0] for fmt, env in envs.items()}
    agents = envs["dict"].possible_agents
    layout = envs["flat"].follower_layout
    policy = MCAFormationPolicy.from_env(envs["dict"])
    states = dict.fromkeys(agents)
    for step in range(320):  # through the first shape switch (t = 30 s), with the memory in use
        before = dict(states)
        acts = {}
        for a in agents:
            acts[a], states[a] = policy.predict(obs["dict"][a], state=before[a])
        if step % 40 == 39:
            memory = np.stack([before[a] for a in agents])
            batch_dict = {k: np.stack([obs["dict"][a][k] for a in agents]) for k in obs["dict"][agents[0]]}
            batch_flat = np.stack([obs["flat"][a] for a in agents])
            np.testing.assert_allclose(batch_flat, np.stack([layout.flatten(obs["dict"][a]) for a in agents]))
            singles = [policy.predict(obs["flat"][a], state=before[a]) for a in agents]
            assert singles[0][0].shape == (2,) and singles[0][1].shape == (STATE_SIZE,)
            results = [policy.predict(batch_dict, state=memory), policy.predict(batch_flat, state=memory),
                       (np.stack([x[0] for x in singles]), np.stack([x[1] for x in singles]))]
            for action, memory_out in results:
                assert action.shape == (len(agents), 2) and memory_out.shape == (len(agents), STATE_SIZE)
                np.testing.assert_allclose(action, np.stack([acts[a] for a in agents]), atol=1e-6)
                np.testing.assert_allclose(memory_out, np.stack([states[a] for a in agents]), atol=1e-9)
        for fmt, env in envs.items():
            obs[fmt] = env.step(acts)[0]
    assert sequence([envs["dict"].formation_task.shape]) == ["line"]


def test_state_is_checked_and_episode_start_clears_it():
    env = formation_v0.parallel_env()
    obs, _ = env.reset(seed=1, options={"layout_seed": 1})
    policy = MCAFormationPolicy.from_env(env)
    assert not policy.predict(obs["follower_0"])[1].any()  # leader at rest: heading unknown, nothing kept
    states = dict.fromkeys(env.agents)
    for _ in range(20):
        acts = {}
        for a in env.agents:
            acts[a], states[a] = policy.predict(obs[a], state=states[a])
        obs = env.step(acts)[0]
    o = obs["follower_0"]
    fresh, memory = policy.predict(o)
    assert memory[0] == 1.0 and np.isfinite(memory).all()
    with pytest.raises(ValueError, match="state"):
        policy.predict(o, state=np.zeros(STATE_SIZE + 1))
    np.testing.assert_allclose(policy.predict(o, state=np.full(STATE_SIZE, np.nan))[0], fresh)
    bent = memory.copy()
    bent[1] += 0.05  # a filtered leader curvature 0.05 1/m off: another set-point heading (item 1)
    assert abs(policy.predict(o, state=bent)[0][1] - fresh[1]) > 0.01
    np.testing.assert_allclose(policy.predict(o, state=bent, episode_start=np.array([True]))[0], fresh)
    # Item 2 reads the node's own motion off target_velocity: a node moving forward at 2 m/s in
    # the leader's frame asks for more speed.
    vx, vy = o["neighbours"][0, 2:4]
    ahead = dict(o, target_velocity=o["target_velocity"] + 2.0 * np.array([vx, vy], np.float32) / math.hypot(vx, vy))
    assert policy.predict(ahead, state=memory)[0][0] > policy.predict(o, state=memory)[0][0] + 0.05


def _singular_observations(layout):
    """Hand-made degenerate observations (flat), on top of zeros."""
    sl = layout.slices
    out = []

    def make(**fields):
        flat = np.zeros(layout.size, dtype=np.float32)
        for key, value in fields.items():
            flat[sl[key]] = np.asarray(value, dtype=np.float32).ravel()
        out.append(flat)

    n_nb, k = layout.n_neighbours, layout.n_obstacles
    make()  # everything zero: target on the ego, cos = sin = 0, leader on the ego at rest
    make(target=[0, 0, 1, 0, 1, 0, 0], neighbours=np.tile([0, 0, 1, 0], (n_nb, 1)))  # all on the ego
    make(target=[-3, 0, 1, 0, 1, 0, 0], neighbours=np.tile([-3, 0, 1, 0], (n_nb, 1)))  # target on the leader
    make(target=[-5, 0, -1, 0, 0, 0, 0], ego=[0.0, layout.gamma_max])  # behind, reversed, standing
    make(target=[0, 4, 0, 1, 2, 10, 10], neighbours=np.tile([0, -6, 0, 1e-7], (n_nb, 1)))  # sideways, c = 10
    make(target=[500, -500, 0, -1, 10, -10, -10], neighbours=np.tile([-500, 500, -10, 10], (n_nb, 1)))
    ob = np.zeros((k, 8))
    ob[:, 4:6] = 0.0  # zero axes
    make(target=[3, 0, 1, 0, 1, 0, 0], obstacles=ob, obstacle_mask=np.ones(k))
    ob = np.tile([1.0, 0, 1, 0, 100, 100, 10, -10], (k, 1))  # the ego deep inside huge moving ellipses
    make(target=[3, 0, 1, 0, 1, 0, 0], obstacles=ob, obstacle_mask=np.ones(k), neighbours=np.tile([3, 0, 1, 0], (n_nb, 1)))
    return out


def test_finite_actions_on_random_and_singular_observations():
    env = formation_v0.parallel_env(observation_format="flat")
    layout = env.follower_layout
    policy = MCAFormationPolicy.from_env(env)
    space = env.observation_space("follower_0")
    space.seed(0)
    rng = np.random.default_rng(0)
    batch = np.stack([space.sample() for _ in range(200)] + _singular_observations(layout))
    states = rng.normal(0.0, 10.0, (len(batch), STATE_SIZE))
    states[::3, 0] = 1.0  # valid memories with random content
    states[::7] = np.nan
    states[1::7] = np.inf
    for state in (None, states):
        actions, new_state = policy.predict(batch, state=state)
        assert actions.shape == (len(batch), 2) and np.isfinite(actions).all()
        assert np.all(np.abs(actions) <= 1.0) and np.isfinite(new_state).all()
    # the same observations one by one, as a Dict, give the same actions
    for flat, act in zip(batch[-8:], policy.predict(batch[-8:])[0]):
        np.testing.assert_allclose(policy.predict(layout.unflatten(flat))[0], act, atol=1e-6)


def test_advance_on_arc_matches_the_circle():
    x, y, th = advance_on_arc(1.0, 2.0, 0.3, 0.1, math.pi * 10.0)  # half a circle of radius 10
    assert math.isclose(th, 0.3 + math.pi)
    assert math.hypot(x - (1.0 - 20.0 * math.sin(0.3)), y - (2.0 + 20.0 * math.cos(0.3))) < 1e-9
    assert np.allclose(advance_on_arc(0.0, 0.0, 0.0, 1e-12, 2.0), (2.0, 0.0, 0.0))


# ------------------------------------------------------------------------------ closed loop
def test_default_env_episode_no_collision_and_error_settles():
    """Layout 2 of the default env (narrow passage): triangle -> line -> triangle, no contact.

    Bounds: during a switch a node slides up to 5 m back and 4 m sideways, starting at 0.8 m/s
    sideways with no forward speed, which a car cannot follow at once: the error peaks there
    (1.8 m at most over the 200 validation layouts), hence 2.5 m. Once a shape has been held for
    20 s (4 / k_r: the node is within 2% of its place) the error stays below 0.5 m, turns
    included (0.36 m at most on layouts 0-7; the inner follower of a turn lags a little), and its
    median below 2 cm (a tracked node on a straight: the measured median is 1-3 mm).
    """
    r = run(formation_v0.parallel_env(), seed=2, options={"layout_seed": 2})
    assert r["success"] and not r["collided"]
    assert sequence(r["shape"]) == ["triangle", "line", "triangle"]
    assert r["error"].max() < 2.5
    switch_times = [0.0] + [r["time"][k - 1] for k in range(1, len(r["shape"])) if r["shape"][k] != r["shape"][k - 1]]
    held = np.array([t - max(s for s in switch_times if s <= t) for t in r["time"]]) >= 20.0
    assert held.sum() > 200
    assert r["error"][held].max() < 0.5 and np.median(r["error"][held]) < 0.02
    assert r["min_separation"] > 2.0 * R_R + 1.0


def test_steering_rate_settles_near_zero_after_a_turn():
    """No chattering: in the turn and on the straight after it.

    The actuator allows 1 rad/s; a follower that bangs the steering between its rate limits has
    an RMS steering rate of tenths of rad/s (the raw observed target, ``leader_state=False``,
    gave 0.54 rad/s over the first 40 s here when the scripted leader's steering was a
    staircase; 0.066 rad/s with its smooth pure pursuit, twice the 0.034 rad/s of the target
    re-derived from the leader's state). Tracking the turn itself needs a few hundredths. 25 s
    after the turn only the leader's residual corrections are left: the measured rate is below
    1e-4 rad/s.
    """
    env = formation_v0.parallel_env(scenario=TURN_THEN_STRAIGHT, max_cycles=700)
    r = run(env)
    assert not r["collided"]
    rate = r["steering_rate"]
    late = r["time"] > 55.0
    assert np.sqrt(np.mean(rate[late] ** 2)) < 5e-3
    assert np.sqrt(np.mean(rate**2)) < 0.1
    assert r["error"][late].max() < 0.05
    # The check sees roughness when there is some: the raw target's, over the first 40 s.
    first = r["time"] <= 40.0 + 1e-9
    raw = run(formation_v0.parallel_env(scenario=TURN_THEN_STRAIGHT, max_cycles=400), config=FormationConfig(leader_state=False))
    assert np.sqrt(np.mean(raw["steering_rate"] ** 2)) > 1.5 * np.sqrt(np.mean(rate[first] ** 2))


def test_follower_ahead_of_its_target_slows_down_instead_of_circling():
    starts = [[0.0, 4.0, 0.0], [0.0, -4.0, 0.0]]  # abreast of the leader, 5 m ahead of their nodes
    r = run(formation_v0.parallel_env(scenario=dict(STRAIGHT, follower_starts=starts), max_cycles=300))
    assert not r["collided"]
    heading = np.abs(np.angle(np.exp(1j * r["pose"][:, :, 2])))
    assert heading.max() < 0.5  # never turned round
    assert (r["speed"] < 0.05).any(axis=0).all()  # each waited for its target
    assert r["error"][-50:].max() < 0.1  # and took its node once the target came


def test_follower_behind_catches_up_within_v_max():
    starts = [[-13.0, 4.0, 0.0], [-13.0, -4.0, 0.0]]  # 8 m behind their nodes
    env = formation_v0.parallel_env(scenario=dict(STRAIGHT, follower_starts=starts), max_cycles=300)
    r = run(env)
    assert not r["collided"]
    assert r["speed"].max() > 0.9 * env.vehicle_params.v_max and r["speed"].max() <= env.vehicle_params.v_max
    assert r["error"][-50:].max() < 0.1


def test_followers_that_must_cross_do_not_collide():
    starts = [[-9.0, -4.0, 0.0], [-9.0, 4.0, 0.0]]  # each starts on the other's side
    r = run(formation_v0.parallel_env(scenario=dict(STRAIGHT, follower_starts=starts), max_cycles=400))
    assert not r["collided"] and r["min_separation"] > 2.0 * R_R
    assert r["error"][-50:].max() < 0.1  # both reached their nodes: no deadlock, no circling


def test_obstacle_on_a_follower_node_path_is_avoided():
    scenario = dict(STRAIGHT, obstacles=[{"center": [30.0, 4.0], "axes": [1.5, 1.5]}])  # on follower_0's lane
    r = run(formation_v0.parallel_env(scenario=scenario, max_cycles=600))
    assert not r["collided"]
    assert any(m[0] == "avoid" for m in r["mode"])
    assert r["error"][-50:].max() < 0.1


def test_leaderboard_runs_the_policy_through_its_formation_runner():
    from mca_gym.leaderboard.runners import FORMATION
    from mca_gym.leaderboard.specs import PolicySource, parse_spec

    spec = parse_spec("baselines.mca_analytic.formation_policy:MCAFormationPolicy", FORMATION.reference)
    FORMATION.check("formation_v0", PolicySource(spec), 1_000_000)
