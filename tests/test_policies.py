"""BoundedStdMlpPolicy: the action std held in its bounds (sampling, log-likelihood, entropy and its
gradient), the YAML keys and their errors, a saved model, and the shipped YAML file."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

import mca_gym  # noqa: F401
from baselines.rl import config as cfg
from baselines.rl.policies import BoundedStdActorCriticPolicy, check_action_std_bounds


def _policy(bounds=(0.1, 0.6), action_space=None, **kwargs) -> BoundedStdActorCriticPolicy:
    obs_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
    action_space = action_space or spaces.Box(-1.0, 1.0, (2,), np.float32)
    return BoundedStdActorCriticPolicy(
        obs_space, action_space, lambda _: 3e-4, net_arch=[8], action_std_bounds=bounds, **kwargs
    )


@pytest.mark.parametrize(
    "value",
    [None, 0.6, [0.6], [0.1, 0.2, 0.3], [0.0, 0.6], [-0.1, 0.6], [0.6, 0.1], ["a", 0.6], [True, 0.6], [float("nan"), 0.6], [0.1, float("inf")]],
)  # fmt: skip
def test_bad_bounds_name_the_keyword(value):
    with pytest.raises(ValueError, match=r"action_std_bounds must be \[low, high\]"):
        check_action_std_bounds(value)
    with pytest.raises(ValueError, match="action_std_bounds"):
        _policy(bounds=value)


@pytest.mark.parametrize("log_std, expected", [(math.log(5.0), 0.6), (math.log(0.01), 0.1), (math.log(0.3), 0.3)])
def test_the_distribution_uses_the_std_clamped_to_its_bounds(log_std, expected):
    torch.manual_seed(0)
    policy = _policy()
    with torch.no_grad():
        policy.log_std.fill_(log_std)
    obs = torch.zeros(1, 3)
    dist = policy.get_distribution(obs)
    assert dist.distribution.stddev.detach().numpy()[0] == pytest.approx([expected, expected], rel=1e-6)
    # The log-likelihood of an action, by the Gaussian density with the bounded std.
    mean = dist.distribution.mean.detach().numpy()[0]
    action = mean + np.array([0.2, -0.1])
    by_hand = sum(-0.5 * (d / expected) ** 2 - math.log(expected) - 0.5 * math.log(2 * math.pi) for d in (0.2, -0.1))
    with torch.no_grad():
        _, log_prob, entropy = policy.evaluate_actions(obs, torch.as_tensor(action[None], dtype=torch.float32))
    assert float(log_prob) == pytest.approx(by_hand, abs=1e-5)
    assert float(entropy) == pytest.approx(2 * (0.5 + 0.5 * math.log(2 * math.pi) + math.log(expected)), abs=1e-5)
    with torch.no_grad():
        samples = np.stack([policy.get_distribution(obs).sample().numpy()[0] for _ in range(4000)])
    assert samples.std(axis=0) == pytest.approx([expected, expected], rel=0.05)


def test_the_entropy_bonus_does_not_push_the_std_beyond_its_bound():
    policy = _policy()
    with torch.no_grad():
        policy.log_std.copy_(torch.tensor([math.log(2.0), math.log(0.3)]))
    _, _, entropy = policy.evaluate_actions(torch.zeros(4, 3), torch.zeros(4, 2))
    entropy.sum().backward()
    grad = policy.log_std.grad.numpy()
    assert grad[0] == 0.0  # above the bound: clamped, no gradient
    assert grad[1] == pytest.approx(4.0)  # inside: d(entropy)/d(log_std) = 1 per sample


def test_a_policy_without_a_diagonal_gaussian_is_refused():
    with pytest.raises(ValueError, match="action_std_bounds needs a Box action space without gSDE"):
        _policy(action_space=spaces.Discrete(3))


@pytest.mark.parametrize(
    "algo, params, message",
    [
        ("ppo", {"policy_kwargs": {"action_std_bounds": [0.1, 0.6]}}, r"unknown policy_kwargs key\(s\) \['action_std_bounds'\]"),
        ("ppo", {"policy": "BoundedStdMlpPolicy", "policy_kwargs": {"action_std_bounds": [0.6, 0.1]}}, "action_std_bounds must be"),
        ("ppo", {"policy": "BoundedStdMlpPolicy", "policy_kwargs": {"action_std_bounds": [0.1, 0.6]}, "use_sde": True}, "cannot be used with use_sde"),
        ("ppo", {"policy": "BoundedStdMlpPolicy", "policy_kwargs": {"action_std": 0.6}}, r"unknown policy_kwargs key\(s\) \['action_std'\]"),
        ("sac", {"policy": "BoundedStdMlpPolicy"}, "policy must be one of"),
    ],
)  # fmt: skip
def test_bad_yaml_settings_name_the_key(algo, params, message):
    with pytest.raises(cfg.ConfigError, match=message):
        cfg.validate_hyperparams(algo, params, "test")


def test_the_yaml_name_becomes_the_class():
    params = {"policy": "BoundedStdMlpPolicy", "policy_kwargs": {"action_std_bounds": [0.1, 0.6]}}
    cfg.validate_hyperparams("ppo", params, "test")
    kwargs = cfg.algo_kwargs(params, spaces.Box(-1.0, 1.0, (2,)))
    assert kwargs["policy"] is BoundedStdActorCriticPolicy
    assert params["policy"] == "BoundedStdMlpPolicy"  # the plain hyperparameters (training.json) keep the name
    assert cfg.algo_kwargs({"policy": "MlpPolicy"}, spaces.Box(-1.0, 1.0, (2,)))["policy"] == "MlpPolicy"


@pytest.mark.usefixtures("one_torch_thread")
def test_a_trained_model_keeps_its_bounds_when_loaded(tmp_path):
    from stable_baselines3 import PPO

    from baselines.rl import train as rl_train
    from tests.test_curriculum import tiny_native_run

    args = tiny_native_run(
        tmp_path, 128, "policy=BoundedStdMlpPolicy", "policy_kwargs.action_std_bounds=[0.2, 0.4]",
        "policy_kwargs.log_std_init=0.0",
    )  # fmt: skip
    assert rl_train.main(args) == 0
    model = PPO.load(tmp_path / "MCAWaypoint-v0__ppo__s3" / "model.zip", device="cpu")
    assert isinstance(model.policy, BoundedStdActorCriticPolicy)
    assert model.policy.action_std_bounds == (0.2, 0.4)
    env = gym.make("MCAWaypoint-v0", observation_format="flat")
    obs, _ = env.reset(seed=2)
    obs_t = model.policy.obs_to_tensor(obs)[0]
    assert model.policy.get_distribution(obs_t).distribution.stddev.detach().numpy()[0] == pytest.approx([0.4, 0.4])
    env.close()


def test_the_navigation_std_yaml_differs_from_ppo_navigation_only_in_the_policy():
    navigation = cfg.load_hyperparams("ppo", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "ppo_navigation.yml")
    bounded = cfg.load_hyperparams("ppo", "MCAWaypoint-v0", cfg.HYPERPARAMS_DIR / "ppo_navigation_std.yml")
    assert bounded.pop("policy") == "BoundedStdMlpPolicy" and navigation.pop("policy") == "MlpPolicy"
    assert bounded["policy_kwargs"].pop("action_std_bounds") == [0.1, 0.6]
    assert bounded == navigation
    cfg.validate_hyperparams("ppo", bounded, "test")
