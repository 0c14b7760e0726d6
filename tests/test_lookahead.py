"""The navigation_lookahead features extractor: arc clearances worked by hand (straight, full lock
round a pillar, a moving obstacle), the cap's shortcut against brute force, padding, the features
of an observation, bad arguments, a trained model, its YAML, the corner it is meant to show, and the
compiled form (baselines.rl.lookahead_kernels) against the numpy one."""

from __future__ import annotations

import math
import sys

import gymnasium as gym
import numpy as np
import pytest
import torch

import mca_gym  # noqa: F401
from baselines.rl import features
from baselines.rl.features import (
    ARC_STEERING,
    NavigationGeometryExtractor,
    NavigationLookaheadExtractor,
    arc_clearances,
    lookahead_backend,
    set_lookahead_backend,
)
from mca_gym.simulator.vehicle import VehicleParams

VEHICLE = VehicleParams()  # l_b 1.28 m, R_R 1.2 m, gamma_max 0.5 rad, 1 rad/s


@pytest.fixture(scope="module")
def flat_env():
    env = gym.make("MCAWaypoint-v0", observation_format="flat")
    yield env
    env.close()


def _circle(x, y, r, vx=0.0, vy=0.0):
    """An observation row for a circle of radius r (orientation 0)."""
    return [x, y, 1.0, 0.0, r, r, vx, vy]


def _clearances(rows, v, gamma, targets, horizon=3.0, n_samples=12, cap=3.0, mask=None):
    rows = np.asarray(rows, dtype=float).reshape(1, -1, 8)
    mask = np.ones(rows.shape[:2]) if mask is None else np.asarray(mask, dtype=float).reshape(1, -1)
    least, first = arc_clearances(rows, mask, np.array([[v, gamma]]), np.asarray(targets, float).reshape(1, -1),
                                  VEHICLE, horizon, n_samples, cap)  # fmt: skip
    return least[0], first[0]


def test_straight_into_a_circle():
    # O_m at x = 2t; the circle (r 1 at x = 5) is touched once 5 - 1 - 2t <= R_R, t >= 1.4 s: the sample at
    # 1.5 s. At 2.5 s O_m is at its centre (the evolute's 0/0 point): clearance -1 - 1.2.
    least, first = _clearances([_circle(5.0, 0.0, 1.0)], v=2.0, gamma=0.0, targets=[0.0])
    assert least[0] == pytest.approx(-2.2) and first[0] == pytest.approx(1.5)


def test_full_lock_round_a_pillar_keeps_a_constant_clearance():
    # Held at gamma_max, O_m circles (0, R) with R = l_b / tan(gamma_max) (eq. 7): a pillar of radius 0.5 there
    # stays R - 0.5 - R_R away, whatever the number of samples.
    radius = 1.28 / math.tan(0.5)
    for n_samples in (3, 12, 40):
        least, first = _clearances([_circle(0.0, radius, 0.5)], 2.0, 0.5, [0.5], n_samples=n_samples)
        assert least[0] == pytest.approx(radius - 1.7, abs=1e-6) and first[0] == math.inf
    # mirrored: a pillar on the right, the right-hand lock
    least, first = _clearances([_circle(0.0, -radius, 0.5)], 2.0, -0.5, [-0.5])
    assert least[0] == pytest.approx(radius - 1.7, abs=1e-6) and first[0] == math.inf


def test_a_moving_obstacle_is_moved_by_its_observed_velocity():
    # standing still; a circle (r 1) 10 m ahead closes at 2 m/s: 10 - 2 x 3 - 1 - 1.2 = 1.8 m at the horizon
    least, first = _clearances([_circle(10.0, 0.0, 1.0, vx=-2.0)], 0.0, 0.0, [0.0])
    assert least[0] == pytest.approx(1.8) and first[0] == math.inf
    # at 3 m/s it touches once 10 - 3t - 1 <= 1.2, t >= 2.6 s: the sample at 2.75 s; -1.2 m at 3 s
    least, first = _clearances([_circle(10.0, 0.0, 1.0, vx=-3.0)], 0.0, 0.0, [0.0])
    assert least[0] == pytest.approx(-1.2) and first[0] == pytest.approx(2.75)


def _random_arcs(n=64, k=5, seed=0):
    """Random ellipses (some moving, some padding) and egos: the arguments of arc_clearances before the vehicle."""
    rng = np.random.default_rng(seed)
    rows = np.zeros((n, k, 8))
    rows[..., :2] = rng.uniform(-12.0, 12.0, (n, k, 2))
    angle = rng.uniform(-math.pi, math.pi, (n, k))
    rows[..., 2], rows[..., 3] = np.cos(angle), np.sin(angle)
    rows[..., 4] = rng.uniform(0.5, 4.0, (n, k))
    rows[..., 5] = rows[..., 4] * rng.uniform(0.2, 1.0, (n, k))
    rows[..., 6:] = rng.uniform(-1.0, 1.0, (n, k, 2))
    mask = (rng.uniform(size=(n, k)) < 0.8).astype(float)
    ego = np.stack((rng.uniform(0.0, 2.0, n), rng.uniform(-0.5, 0.5, n)), axis=-1)
    targets = np.stack([ego[:, 1] if u is None else np.full(n, 0.5 * u) for u in ARC_STEERING], axis=-1)
    return rows, mask, ego, targets


def test_the_cap_only_shortens_the_work():
    arcs = _random_arcs()
    capped = arc_clearances(*arcs, VEHICLE, 3.0, 12, 3.0)
    brute = arc_clearances(*arcs, VEHICLE, 3.0, 12, 1e9)
    np.testing.assert_allclose(capped[0], np.minimum(brute[0], 3.0), atol=1e-9)
    np.testing.assert_array_equal(capped[1], brute[1])
    assert (capped[0] < 3.0).any() and (capped[0] == 3.0).any() and np.isfinite(capped[1]).any()


def test_padding_rows_read_as_free():
    rows = [_circle(3.0, 0.0, 1.0), [0.0] * 8]
    least, first = _clearances(rows, 2.0, 0.0, [0.0], mask=[0.0, 0.0])
    assert least[0] == 3.0 and first[0] == math.inf


def test_lookahead_features_of_an_observation_by_hand(flat_env):
    extractor = NavigationLookaheadExtractor(flat_env.observation_space)
    assert extractor.features_dim == 94 + 8 + 5 * 4 + 6 * 2
    obs, _ = flat_env.reset(seed=0)
    obs = obs.copy()
    obs[0:2] = (2.0, 0.0)  # v, gamma
    obs[13:21] = _circle(5.0, 0.0, 1.0)
    obs[21:53] = 0.0
    obs[53:58] = (1.0, 0.0, 0.0, 0.0, 0.0)
    out = extractor(torch.as_tensor(obs[None])).numpy()[0]
    np.testing.assert_allclose(out[:122], NavigationGeometryExtractor(flat_env.observation_space)(torch.as_tensor(obs[None])).numpy()[0])
    arcs = out[122:].reshape(6, 2)  # -1, -1/2, 0, 1/2, 1 x gamma_max, the current gamma
    np.testing.assert_allclose(arcs[2], [-2.2 / 10.0, 1.5 / 3.0], atol=1e-6)  # straight: test_straight_into_a_circle
    np.testing.assert_allclose(arcs[5], arcs[2])  # the current gamma is 0
    np.testing.assert_allclose(arcs[0], arcs[4], atol=1e-6)  # a centred circle: the two turns mirror each other
    np.testing.assert_allclose(arcs[1], arcs[3], atol=1e-6)
    assert arcs[4, 0] > arcs[3, 0] > arcs[2, 0]  # the harder the turn, the wider the pass


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"horizon": 0.0}, "horizon must be"),
        ({"horizon": math.nan}, "horizon must be"),
        ({"cap": -1.0}, "cap must be"),
        ({"n_samples": 0}, "n_samples must be"),
        ({"n_samples": 1.5}, "n_samples must be"),
        ({"n_samples": True}, "n_samples must be"),
        ({"vehicle": "shuttle"}, "vehicle must be"),
        ({"vehicle": {"wheelbase": 1.0, "mass": 3.0}}, r"vehicle has unknown VehicleParams field\(s\) \['mass'\]"),
        ({"vehicle": {"wheelbase": -1.0}}, "wheelbase"),
    ],
)
def test_bad_lookahead_arguments_name_the_argument(flat_env, kwargs, message):
    with pytest.raises(ValueError, match=message):
        NavigationLookaheadExtractor(flat_env.observation_space, **kwargs)


def test_a_vehicle_mapping_reaches_the_arcs(flat_env):
    extractor = NavigationLookaheadExtractor(flat_env.observation_space, vehicle={"radius": 0.7})
    assert extractor.vehicle == VehicleParams(radius=0.7)


@pytest.mark.usefixtures("one_torch_thread")
def test_a_model_with_the_lookahead_extractor_loads_with_its_arcs(tmp_path, flat_env):
    from stable_baselines3 import PPO

    from baselines.rl import train as rl_train
    from tests.test_curriculum import tiny_native_run

    args = tiny_native_run(
        tmp_path, 128, "policy_kwargs.features_extractor_class=navigation_lookahead",
        "policy_kwargs.features_extractor_kwargs={horizon: 2.0, n_samples: 8}",
        "normalize={norm_obs: false, norm_reward: true}",
    )  # fmt: skip
    assert rl_train.main(args) == 0
    model = PPO.load(tmp_path / "MCAWaypoint-v0__ppo__s3" / "model.zip", device="cpu")
    extractor = model.policy.features_extractor
    assert isinstance(extractor, NavigationLookaheadExtractor) and extractor.features_dim == 134
    assert (extractor.horizon, extractor.n_samples) == (2.0, 8)  # the YAML's kwargs reached it


def test_the_ppo_lookahead_yaml_differs_from_ppo_navigation_in_the_extractor_and_the_budget():
    from baselines.rl import config as cfg

    navigation = cfg.load_hyperparams("ppo", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "ppo_navigation.yml")
    lookahead = cfg.load_hyperparams("ppo", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "ppo_lookahead.yml")
    assert lookahead["policy_kwargs"].pop("features_extractor_class") == "navigation_lookahead"
    assert navigation["policy_kwargs"].pop("features_extractor_class") == "navigation_geometry"
    assert (lookahead.pop("n_timesteps"), navigation.pop("n_timesteps")) == (1200000, 2000000)
    assert lookahead == navigation


def test_the_10m_yaml_differs_from_ppo_lookahead_in_the_budget_and_the_update_size():
    from baselines.rl import config as cfg

    short = cfg.load_hyperparams("ppo", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "ppo_lookahead.yml")
    long = cfg.load_hyperparams("ppo", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "ppo_lookahead_10m.yml")
    assert (long.pop("n_timesteps"), short.pop("n_timesteps")) == (10_000_000, 1_200_000)
    assert (long.pop("learning_rate"), short.pop("learning_rate")) == ("lin_3.0e-4", 3.0e-4)
    assert long.pop("target_kl") == 0.03 and "target_kl" not in short
    assert long == short


def test_the_sac_lookahead_yaml_is_the_tuned_sac_with_ppo_lookaheads_recipe():
    from baselines.rl import config as cfg

    tuned = cfg.load_hyperparams("sac", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "tuned" / "sac_MCAWaypoint-v0.yml")
    sac = cfg.load_hyperparams("sac", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "sac_lookahead.yml")
    ppo = cfg.load_hyperparams("ppo", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "ppo_lookahead.yml")
    for key in ("env_kwargs", "train_env_kwargs", "final_leg_progress", "approach_shaping"):
        assert sac.pop(key) == ppo[key]
        tuned.pop(key, None)
    assert sac["policy_kwargs"].pop("features_extractor_class") == ppo["policy_kwargs"]["features_extractor_class"]
    assert sac["policy_kwargs"].pop("features_extractor_kwargs") == {"memo_scope": "run", "memo_size": sac["buffer_size"]}
    assert sac["policy_kwargs"].pop("share_features_extractor") is True
    assert sac.pop("normalize") == {"norm_obs": False, "norm_reward": False}  # the extractor scales the raw observation
    assert tuned.pop("normalize")["norm_obs"] is True
    assert (sac.pop("n_timesteps"), tuned.pop("n_timesteps")) == (300_000, 150_000)
    assert sac == {**tuned, "learning_rate": pytest.approx(tuned["learning_rate"], rel=1e-3)}


def test_the_held_steering_arc_shows_the_corner_ppo_navigation_cuts(flat_env):
    """The README's finding, on validation layout 1000050 (ppo-navigation s2 cuts the corner there): more than
    1.5 s before the contact, the arc of the steering it holds already touches the obstacle, going straight does not."""
    from stable_baselines3 import PPO

    model = PPO.load("baselines/rl/checkpoints/MCAWaypoint-v0__ppo-navigation__s2/model.zip", device="cpu")
    obs, _ = flat_env.reset(seed=1000050, options={"layout_seed": 1000050})
    seen = [obs]
    while True:
        obs, _, terminated, truncated, info = flat_env.step(model.predict(obs, deterministic=True)[0])
        seen.append(obs)
        if terminated or truncated:
            break
    assert info["collision"]
    arcs = NavigationLookaheadExtractor(flat_env.observation_space)(torch.as_tensor(np.array(seen))).numpy()[:, 122:]
    first = arcs[:, 1::2]  # first contact / horizon, per arc
    warned = np.flatnonzero((first[:, 5] < 1.0) & (first[:, 2] == 1.0))
    assert len(warned) and len(seen) - 1 - warned[0] > 15


# ------------------------------------------------------------ the compiled form
@pytest.fixture
def restore_backend():
    yield
    set_lookahead_backend("numpy")


@pytest.mark.parametrize("cap", [3.0, 1e9])
def test_the_compiled_lookahead_equals_the_numpy_one(cap):
    kernels = pytest.importorskip("baselines.rl.lookahead_kernels")
    cases = [_random_arcs(seed=s) for s in range(3)]
    # the hand cases: straight through a circle's centre (the evolute's 0/0), full lock, a moving obstacle, padding
    lock = 1.28 / math.tan(0.5)
    for rows, v, gamma, target in (
        ([_circle(5.0, 0.0, 1.0)], 2.0, 0.0, 0.0),
        ([_circle(0.0, lock, 0.5)], 2.0, 0.5, 0.5),
        ([_circle(10.0, 0.0, 1.0, vx=-3.0)], 0.0, 0.0, 0.0),
    ):
        cases.append((np.array([rows], float), np.ones((1, 1)), np.array([[v, gamma]]), np.array([[target]])))
    cases.append((np.zeros((2, 3, 8)), np.zeros((2, 3)), np.array([[1.0, 0.1], [0.0, 0.0]]), np.zeros((2, 1))))
    for case in cases:
        for n_samples in (1, 12):
            want = arc_clearances(*case, VEHICLE, 3.0, n_samples, cap)
            got = kernels.arc_clearances(*case, VEHICLE, 3.0, n_samples, cap)
            np.testing.assert_allclose(got[0], want[0], rtol=0.0, atol=1e-12)
            np.testing.assert_array_equal(got[1], want[1])
    assert kernels.arc_clearances(*cases[3], VEHICLE, 3.0, 12, cap)[0][0, 0] == pytest.approx(-2.2)


@pytest.mark.usefixtures("restore_backend")
def test_the_numba_backend_gives_the_extractor_the_same_features(flat_env):
    pytest.importorskip("numba")
    seen, rng = [], np.random.default_rng(3)
    for seed in (0, 1):
        obs, _ = flat_env.reset(seed=seed)
        for _ in range(150):
            seen.append(obs)
            obs, _, terminated, truncated, _ = flat_env.step(np.array([0.6, 0.0]) + rng.uniform(-0.4, 0.4, 2))
            if terminated or truncated:
                break
    batch = torch.as_tensor(np.array(seen))
    extractor = NavigationLookaheadExtractor(flat_env.observation_space).eval()  # eval mode: nothing kept between calls
    want = extractor(batch)
    set_lookahead_backend("numba")
    assert lookahead_backend() == "numba"
    got = extractor(batch)
    torch.testing.assert_close(got, want, rtol=0.0, atol=1e-6)
    assert (want[:, -12::2] < 0.3).any()  # some arc comes within the cap


@pytest.mark.usefixtures("restore_backend")
def test_a_bad_lookahead_backend_is_a_value_error_naming_it(monkeypatch):
    with pytest.raises(ValueError, match=r"backend must be one of \('numpy', 'numba'\), got 'torch'"):
        set_lookahead_backend("torch")
    assert lookahead_backend() == "numpy" and features._lookahead["function"] is None
    monkeypatch.setitem(sys.modules, "baselines.rl.lookahead_kernels", None)  # numba missing
    with pytest.raises(ValueError, match="backend 'numba' needs the numba package"):
        set_lookahead_backend("numba")
    assert lookahead_backend() == "numpy"


@pytest.mark.usefixtures("restore_backend")
def test_train_refuses_a_bad_lookahead_backend_before_making_a_run(tmp_path):
    from baselines.rl import config as cfg
    from baselines.rl import train

    with pytest.raises(cfg.ConfigError, match="--lookahead-backend: backend must be one of"):
        train.train(cfg.TrainArgs(out=str(tmp_path), lookahead_backend="fortran"))
    assert not list(tmp_path.iterdir()) and lookahead_backend() == "numpy"
    assert train.parse_args(["--lookahead-backend", "numba"]).lookahead_backend == "numba"


@pytest.mark.parametrize("cls", [NavigationGeometryExtractor, NavigationLookaheadExtractor])
def test_training_mode_computes_each_observation_once_and_changes_nothing(flat_env, cls, monkeypatch):
    seen = []
    for seed in (0, 1):
        obs, _ = flat_env.reset(seed=seed)
        for _ in range(40):
            seen.append(obs)
            obs, *_ = flat_env.step(np.array([0.6, 0.2]))
    batch = torch.as_tensor(np.array(seen))
    extractor = cls(flat_env.observation_space).eval()
    want = extractor(batch)
    calls = []
    numpy_features = extractor.numpy_features
    monkeypatch.setattr(extractor, "numpy_features", lambda raw: calls.append(len(raw)) or numpy_features(raw))
    extractor(batch)
    assert calls == [80] and not extractor._memo  # eval mode (rollouts, predict): computed afresh, nothing kept
    extractor.train()
    first = extractor(batch[:50])
    again = extractor(batch.flip(0))  # an epoch's shuffled minibatch: only the 30 new observations are computed
    assert calls == [80, 50, 30] and len(extractor._memo) == 80
    torch.testing.assert_close(first, want[:50], rtol=0.0, atol=0.0)
    torch.testing.assert_close(again, want.flip(0), rtol=0.0, atol=0.0)
    extractor.eval()
    assert not extractor._memo  # a new rollout: the kept features are dropped
    extractor.train()
    extractor(batch[:5])
    assert calls[-1] == 5
    monkeypatch.setattr(features, "MEMO_SIZE", 59)  # full: the oldest are dropped first
    torch.testing.assert_close(extractor(batch[:60]), want[:60], rtol=0.0, atol=0.0)
    assert calls[-1] == 55 and len(extractor._memo) == 59
    extractor(batch[1:60])
    assert calls[-1] == 55  # nothing new: observations 1-59 were kept
    extractor(batch[:1])
    assert calls[-1] == 1 and len(extractor._memo) == 59  # observation 0, the oldest, had been dropped


def _driven(flat_env, steps=40, seeds=(0, 1)):
    seen = []
    for seed in seeds:
        obs, _ = flat_env.reset(seed=seed)
        for _ in range(steps):
            seen.append(obs)
            obs, *_ = flat_env.step(np.array([0.6, 0.2]))
    return torch.as_tensor(np.array(seen))


def _counting(extractor, monkeypatch):
    calls = []
    numpy_features = extractor.numpy_features
    monkeypatch.setattr(extractor, "numpy_features", lambda raw: calls.append(len(raw)) or numpy_features(raw))
    return calls


def test_the_run_scoped_memo_is_kept_across_modes_and_changes_nothing(flat_env, monkeypatch):
    batch = _driven(flat_env)
    want = NavigationLookaheadExtractor(flat_env.observation_space).eval()(batch)
    extractor = NavigationLookaheadExtractor(flat_env.observation_space, memo_scope="run", memo_size=70).eval()
    calls = _counting(extractor, monkeypatch)
    torch.testing.assert_close(extractor(batch[:50]), want[:50], rtol=0.0, atol=0.0)  # a rollout fills it
    extractor.train()  # an update: the rollout's observations are not computed again
    torch.testing.assert_close(extractor(batch.flip(0)), want.flip(0), rtol=0.0, atol=0.0)
    assert calls == [50, 30] and len(extractor._memo) == 70  # 80 computed, the 10 oldest dropped
    extractor.eval()  # a target network in eval mode reads it too
    torch.testing.assert_close(extractor(batch[10:]), want[10:], rtol=0.0, atol=0.0)
    assert calls == [50, 30]
    monkeypatch.setitem(features._lookahead, "backend", "numba-like")  # kept values are one backend's
    extractor(batch[10:20])
    assert calls[-1] == 10 and len(extractor._memo) == 10


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"memo_scope": "epoch"}, "memo_scope must be one of"),
        ({"memo_scope": None}, "memo_scope must be one of"),
        ({"memo_size": 0}, r"memo_size must be an integer in \[1,"),
        ({"memo_size": 10.0}, "memo_size must be an integer"),
    ],
)
@pytest.mark.parametrize("cls", [NavigationGeometryExtractor, NavigationLookaheadExtractor])
def test_bad_memo_arguments_name_the_argument(flat_env, cls, kwargs, message):
    with pytest.raises(ValueError, match=message):
        cls(flat_env.observation_space, **kwargs)


@pytest.mark.usefixtures("one_torch_thread")
def test_sac_lookahead_computes_each_observation_once_per_extractor(monkeypatch):
    # sac_lookahead.yml's memo_scope: run. A SAC update passes its replay samples through the shared
    # actor/critic extractor and the target critic's (SB3 keeps it in eval mode); with the run memo each
    # extractor computes an observation only the first time it sees it, the values unchanged.
    from baselines.rl import config as cfg
    from baselines.rl.tune import build_trial

    params = cfg.load_hyperparams(
        "sac", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "sac_lookahead.yml",
        overrides=["learning_starts=40", "batch_size=32", "buffer_size=1000", "policy_kwargs.net_arch=[16]"],
    )  # fmt: skip
    computed: dict[int, list[bytes]] = {}
    numpy_features = NavigationLookaheadExtractor.numpy_features

    def spy(self, raw):
        computed.setdefault(id(self), []).extend(row.tobytes() for row in raw)
        return numpy_features(self, raw)

    monkeypatch.setattr(NavigationLookaheadExtractor, "numpy_features", spy)
    model, eval_env, _ = build_trial("sac", "MCAWaypoint-v0", params, 0, 1, "native")
    try:
        model.learn(200)
        policy, buffer = model.policy, model.replay_buffer
        assert policy.actor.features_extractor is policy.critic.features_extractor
        assert policy.critic_target.features_extractor.memo_size == 300_000
        n = buffer.pos
        seen = {row.tobytes() for row in buffer.observations[:n, 0]} | {row.tobytes() for row in buffer.next_observations[:n, 0]}
        assert len(computed) == 2 and model.num_timesteps == 200
        for rows in computed.values():  # 40 updates x 4 gradient steps x 6 batches of 32 without the memo
            assert len(rows) == len(set(rows)) and set(rows) <= seen
        obs = torch.as_tensor(buffer.next_observations[:n, 0])
        fresh = NavigationLookaheadExtractor(eval_env.observation_space).eval()
        torch.testing.assert_close(policy.critic_target.features_extractor(obs), fresh(obs), rtol=0.0, atol=0.0)
    finally:
        model.env.close()
        eval_env.close()
