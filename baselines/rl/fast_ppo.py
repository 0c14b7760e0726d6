"""fast-ppo: large-batch PPO on the native batched env, in one file, CleanRL style.

    python -m baselines.rl.train --env MCAWaypoint-v0 --algo fast-ppo --seed 1 --timesteps 2000000 --eval-freq 0

Why not SB3's own PPO: the native batched env (:mod:`mca_gym.batched`) steps 1,024 episodes in
a few milliseconds, and SB3's rollout buffer, per-step callbacks and per-minibatch bookkeeping
then set the pace. This trainer keeps SB3's *policy* (``ActorCriticPolicy``, the network, its
Gaussian head and ``predict``) and SB3's observation statistics (``RunningMeanStd``, the
formula of ``VecNormalize``), and replaces the loop: many envs, short rollouts, a few big
minibatches (the recipe of PureJaxRL, CleanRL with EnvPool and Sample Factory). What it saves
is what ``PPO.load`` and the leaderboard read: ``model.zip`` and ``vecnormalize.pkl``, so a run
is evaluated with ``mca-leaderboard evaluate --policy sb3:PPO:RUN/model.zip`` on the pymunk env.

The loop, per update (``n_steps`` x ``num_envs`` transitions):

- rollout: observations normalized with the running statistics (updated from every batch, as
  ``VecNormalize`` does in training), actions sampled and clipped to the action space for the
  env (the unclipped sample is what is scored, as in SB3), rewards scaled by the running
  standard deviation of the discounted return (``norm_reward``); a truncated episode (time
  limit) is bootstrapped with the value of its last observation (SB3's ``TimeLimit.truncated``);
- GAE(lambda) advantages, normalized per minibatch; ``n_epochs`` passes over ``n_minibatches``
  shuffled minibatches; clipped surrogate, value loss, entropy bonus, gradient-norm clipping;
  learning rate falling linearly to 0 at the run's total steps.

A run writes, under ``<out>/<env>__fast-ppo__s<seed>/``: ``model.zip`` + ``vecnormalize.pkl``,
``best/`` (the best validation success, when ``--eval-freq`` > 0), ``training.json``,
``progress.csv`` (one row per update; TensorBoard files too with ``--tensorboard``) and
``checkpoints/state.pt``, from which ``--resume`` continues bit for bit (the env's state, every
generator and the optimizer are saved with the weights).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import pickle
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
import yaml
from gymnasium.vector import AutoresetMode

import mca_gym  # noqa: F401  (registers the envs)

from baselines.rl.config import ConfigError, apply_overrides, merge

HYPERPARAMS_FILE = Path(__file__).resolve().parent / "hyperparams" / "fast_ppo.yml"
STATE_FILE = "state.pt"
PROGRESS_FILE = "progress.csv"
ALGO = "fast-ppo"
RECENT_EPISODES = 200
"""Episodes over which the progress bar's and the CSV's success and collision rates are taken."""


@dataclass
class FastPPOConfig:
    """Hyperparameters of fast-ppo (``hyperparams/fast_ppo.yml``, then ``--hyperparams KEY=VALUE``)."""

    num_envs: int = 1024
    n_steps: int = 32
    """Rollout length per env; an update uses n_steps x num_envs transitions."""
    n_epochs: int = 4
    n_minibatches: int = 4
    learning_rate: float = 3e-4
    """Initial Adam learning rate, falling linearly to 0 at the run's total steps."""
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.001
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    net_arch: list[int] = field(default_factory=lambda: [64, 64])
    """Hidden layers of the policy and of the value network (separate networks, tanh)."""
    log_std_init: float = -0.5
    norm_obs: bool = True
    norm_reward: bool = True
    clip_obs: float = 10.0
    clip_reward: float = 10.0
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the training env (e.g. reward_weights); evaluation uses the env's own."""

    def __post_init__(self) -> None:
        for name in ("num_envs", "n_steps", "n_epochs", "n_minibatches"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f"fast-ppo {name} must be a positive integer, got {value!r}")
        if (self.num_envs * self.n_steps) % self.n_minibatches:
            raise ConfigError(
                f"fast-ppo n_minibatches={self.n_minibatches} must divide num_envs x n_steps = {self.num_envs * self.n_steps}"
            )
        for name, lo, hi in (("learning_rate", 0.0, 1.0), ("gamma", 0.0, 1.0), ("gae_lambda", 0.0, 1.0), ("clip_range", 0.0, 10.0),
                             ("clip_obs", 0.0, math.inf), ("clip_reward", 0.0, math.inf), ("max_grad_norm", 0.0, math.inf)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo < value <= hi:
                raise ConfigError(f"fast-ppo {name} must be a number in ({lo}, {hi}], got {value!r}")
        for name in ("ent_coef", "vf_coef", "log_std_init"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"fast-ppo {name} must be a finite number, got {value!r}")
        if not isinstance(self.net_arch, list) or not self.net_arch or not all(
            isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in self.net_arch
        ):
            raise ConfigError(f"fast-ppo net_arch must be a non-empty list of positive integers, got {self.net_arch!r}")
        for name in ("norm_obs", "norm_reward"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"fast-ppo {name} must be true or false, got {getattr(self, name)!r}")
        if not isinstance(self.env_kwargs, dict):
            raise ConfigError(f"fast-ppo env_kwargs must be a mapping, got {self.env_kwargs!r}")

    @property
    def batch_size(self) -> int:
        """Transitions per update."""
        return self.num_envs * self.n_steps


def load_config(env_id: str, overrides: list[str] | None = None, path: Path | None = None) -> FastPPOConfig:
    """``default:`` < the env's block of the YAML file < ``KEY=VALUE`` overrides, as a checked config."""
    path = path or HYPERPARAMS_FILE
    with open(path, encoding="utf-8") as f:
        table = yaml.safe_load(f) or {}
    params = apply_overrides(merge(table.get("default") or {}, table.get(env_id) or {}), overrides or [])
    params.pop("n_timesteps", None)
    known = {f.name for f in dataclasses.fields(FastPPOConfig)}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ConfigError(f"fast-ppo: unknown hyperparameter(s) {unknown}; known: {sorted(known)}")
    if "learning_rate" in params and isinstance(params["learning_rate"], int):
        params["learning_rate"] = float(params["learning_rate"])
    return FastPPOConfig(**params)


def default_timesteps(env_id: str, path: Path | None = None) -> int:
    """The YAML ``n_timesteps`` of ``env_id`` (default block, then the env's)."""
    with open(path or HYPERPARAMS_FILE, encoding="utf-8") as f:
        table = yaml.safe_load(f) or {}
    return int(merge(table.get("default") or {}, table.get(env_id) or {}).get("n_timesteps", 2_000_000))


# ----------------------------------------------------------------------------- envs


def make_train_env(env_id: str, config: FastPPOConfig, seed_set: str = "train") -> gym.vector.VectorEnv:
    """The native batched env of ``env_id``, same-step autoreset, on ``seed_set``'s layouts."""
    from baselines.rl.envs import has_native_vector_env, is_mca_env, native_backend

    if not (is_mca_env(env_id) and has_native_vector_env(env_id)):
        raise ConfigError(f"--algo fast-ppo needs an env with a native batched env (the MCAWaypoint ids), got {env_id!r}")
    kwargs = {"backend": native_backend(), **config.env_kwargs}
    return gym.make_vec(env_id, num_envs=config.num_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP, seed_set=seed_set, **kwargs)


def build_model(env_id: str, config: FastPPOConfig, seed: int, device: str) -> Any:
    """An SB3 PPO whose policy is trained here; its spaces come from one pymunk env (flat observation).

    Only ``model.policy`` (network and optimizer) is used while training; the model object is
    what :func:`save_policy` writes, so the run loads with ``PPO.load``. (Its own ``n_steps`` and
    ``batch_size`` describe this one-env skeleton, not the training: ``training.json`` has those.)
    """
    from stable_baselines3 import PPO

    env = gym.make(env_id, observation_format="flat")
    policy_kwargs = {"net_arch": {"pi": list(config.net_arch), "vf": list(config.net_arch)},
                     "activation_fn": torch.nn.Tanh, "log_std_init": config.log_std_init}
    return PPO("MlpPolicy", env, learning_rate=config.learning_rate, n_steps=config.n_steps, batch_size=config.n_steps,
               n_epochs=config.n_epochs, gamma=config.gamma, gae_lambda=config.gae_lambda, clip_range=config.clip_range,
               ent_coef=config.ent_coef, vf_coef=config.vf_coef, max_grad_norm=config.max_grad_norm,
               policy_kwargs=policy_kwargs, seed=seed, device=device, verbose=0)


class Normalizer:
    """VecNormalize's observation and reward scaling, on batches (SB3's RunningMeanStd and formulas)."""

    def __init__(self, obs_shape: tuple[int, ...], num_envs: int, config: FastPPOConfig) -> None:
        from stable_baselines3.common.running_mean_std import RunningMeanStd

        self.config = config
        self.obs_rms = RunningMeanStd(shape=obs_shape)
        self.ret_rms = RunningMeanStd(shape=())
        self.returns = np.zeros(num_envs)
        self.epsilon = 1e-8

    def observations(self, obs: np.ndarray, update: bool) -> np.ndarray:
        """``obs`` normalized (float32), the statistics first updated with it when ``update``."""
        if not self.config.norm_obs:
            return obs.astype(np.float32, copy=False)
        if update:
            self.obs_rms.update(obs)
        out = (obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self.epsilon)
        return np.clip(out, -self.config.clip_obs, self.config.clip_obs).astype(np.float32)

    def rewards(self, rewards: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """Rewards over the running std of the discounted return (VecNormalize's norm_reward)."""
        if not self.config.norm_reward:
            return rewards.astype(np.float32, copy=False)
        self.returns = self.returns * self.config.gamma + rewards
        self.ret_rms.update(self.returns)
        out = np.clip(rewards / np.sqrt(self.ret_rms.var + self.epsilon), -self.config.clip_reward, self.config.clip_reward)
        self.returns[dones] = 0.0
        return out.astype(np.float32)

    def vecnormalize(self, env_id: str) -> Any:
        """A VecNormalize holding these statistics (frozen), for ``vecnormalize.pkl``."""
        from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

        vn = VecNormalize(DummyVecEnv([lambda: gym.make(env_id, observation_format="flat")]), norm_obs=self.config.norm_obs,
                          norm_reward=self.config.norm_reward, clip_obs=self.config.clip_obs,
                          clip_reward=self.config.clip_reward, gamma=self.config.gamma, epsilon=self.epsilon)
        vn.obs_rms = self.obs_rms.copy()
        vn.ret_rms = self.ret_rms.copy()
        vn.training = False
        return vn


# ----------------------------------------------------------------------------- evaluation


def evaluate_native(model: Any, normalizer: Normalizer, env_id: str, n_episodes: int) -> dict[str, float]:
    """Deterministic episodes on the first ``n_episodes`` validation layouts, in one native batch.

    Success, collision and timeout rates and the mean return (env reward, not normalized).
    """
    from mca_gym.scenarios.generator import SUITES

    env = gym.make_vec(env_id, num_envs=n_episodes, vectorization_mode="vector_entry_point",
                       autoreset_mode=AutoresetMode.DISABLED, seed_set="validation")
    obs, _ = env.reset(seed=0, options={"layout_seed": np.asarray(SUITES["validation"][:n_episodes], dtype=np.int64)})
    done = np.zeros(n_episodes, dtype=bool)
    success = np.zeros(n_episodes, dtype=bool)
    collision = np.zeros(n_episodes, dtype=bool)
    returns = np.zeros(n_episodes)
    with torch.no_grad():
        while not done.all():
            x = torch.as_tensor(normalizer.observations(obs, update=False), device=model.device)
            action = model.policy._predict(x, deterministic=True).cpu().numpy()
            obs, reward, term, trunc, info = env.step(np.clip(action, -1.0, 1.0))
            live = ~done
            returns[live] += reward[live]
            ended = (term | trunc) & live
            success |= ended & np.asarray(info["is_success"], dtype=bool)
            collision |= ended & np.asarray(info["collision"], dtype=bool)
            done |= ended
    env.close()
    return {"success_rate": float(success.mean()), "collision_rate": float(collision.mean()),
            "timeout_rate": float((~success & ~collision).mean()), "mean_return": float(returns.mean())}


# ----------------------------------------------------------------------------- training


@dataclass
class TrainState:
    """What a checkpoint holds beyond the model: the counters and the recent episodes."""

    update: int = 0
    global_step: int = 0
    wall_time_s: float = 0.0
    best_success: float = -1.0
    recent_success: deque = field(default_factory=lambda: deque(maxlen=RECENT_EPISODES))
    recent_collision: deque = field(default_factory=lambda: deque(maxlen=RECENT_EPISODES))
    recent_return: deque = field(default_factory=lambda: deque(maxlen=RECENT_EPISODES))


class FastPPO:
    """The trainer (module docstring). ``learn(total)`` runs updates until ``total`` env steps."""

    def __init__(self, env_id: str, config: FastPPOConfig, seed: int, device: str = "cpu") -> None:
        self.env_id, self.config, self.seed = env_id, config, seed
        self.device = torch.device("cuda" if device == "auto" and torch.cuda.is_available() else ("cpu" if device == "auto" else device))
        self.model = build_model(env_id, config, seed, str(self.device))
        self.policy = self.model.policy
        self.env = make_train_env(env_id, config)
        self.normalizer = Normalizer(self.env.single_observation_space.shape, config.num_envs, config)
        self.state = TrainState()
        self.rng = np.random.default_rng(seed)
        raw, _ = self.env.reset(seed=seed)
        self.obs = self.normalizer.observations(raw, update=True)
        self.returns = np.zeros(config.num_envs)
        n, e, d = config.n_steps, config.num_envs, self.env.single_observation_space.shape[0]
        self.buf_obs = torch.zeros((n, e, d), device=self.device)
        self.buf_act = torch.zeros((n, e, 2), device=self.device)
        self.buf_logp = torch.zeros((n, e), device=self.device)
        self.buf_val = torch.zeros((n, e), device=self.device)
        self.buf_rew = torch.zeros((n, e), device=self.device)
        self.buf_done = torch.zeros((n, e), device=self.device)
        self.timing = {"env_s": 0.0, "forward_s": 0.0, "update_s": 0.0}

    # -------------------------------------------------------------- rollout
    @torch.no_grad()
    def collect(self) -> None:
        """One rollout of n_steps x num_envs transitions into the buffers."""
        cfg, policy = self.config, self.policy
        for t in range(cfg.n_steps):
            t0 = time.perf_counter()
            x = torch.as_tensor(self.obs, device=self.device)
            actions, values, logp = policy(x)
            act = actions.cpu().numpy()
            t1 = time.perf_counter()
            raw, reward, term, trunc, info = self.env.step(np.clip(act, -1.0, 1.0))
            t2 = time.perf_counter()
            done = term | trunc
            self.returns += reward
            scaled = self.normalizer.rewards(reward, done)
            if done.any():
                self._episodes_ended(done, info)
                cut = np.flatnonzero(trunc & ~term)
                if cut.size:  # bootstrap a time-limit truncation with the value of its last observation
                    final_obs = np.stack([np.asarray(info["final_obs"][i], dtype=np.float32) for i in cut])
                    last = self.normalizer.observations(final_obs, update=False)
                    v = policy.predict_values(torch.as_tensor(last, device=self.device)).flatten().cpu().numpy()
                    scaled[cut] += cfg.gamma * v
            self.buf_obs[t] = x
            self.buf_act[t] = actions
            self.buf_logp[t] = logp
            self.buf_val[t] = values.flatten()
            self.buf_rew[t] = torch.as_tensor(scaled, device=self.device)
            self.buf_done[t] = torch.as_tensor(done, dtype=torch.float32, device=self.device)
            self.obs = self.normalizer.observations(raw, update=True)
            self.timing["forward_s"] += t1 - t0
            self.timing["env_s"] += t2 - t1
        self.state.global_step += cfg.batch_size

    def _episodes_ended(self, done: np.ndarray, info: dict[str, Any]) -> None:
        final = info["final_info"]
        for i in np.flatnonzero(done):
            self.state.recent_success.append(bool(final["is_success"][i]))
            self.state.recent_collision.append(bool(final["collision"][i]))
            self.state.recent_return.append(float(self.returns[i]))
        self.returns[done] = 0.0

    # -------------------------------------------------------------- update
    def update(self, progress_remaining: float) -> dict[str, float]:
        """GAE, then n_epochs x n_minibatches clipped-surrogate steps; returns the losses."""
        t0 = time.perf_counter()
        cfg, policy = self.config, self.policy
        lr = cfg.learning_rate * progress_remaining
        for group in policy.optimizer.param_groups:
            group["lr"] = lr
        with torch.no_grad():
            next_value = policy.predict_values(torch.as_tensor(self.obs, device=self.device)).flatten()
            advantages = torch.zeros_like(self.buf_rew)
            last = torch.zeros_like(next_value)
            for t in reversed(range(cfg.n_steps)):
                nxt = next_value if t == cfg.n_steps - 1 else self.buf_val[t + 1]
                live = 1.0 - self.buf_done[t]
                delta = self.buf_rew[t] + cfg.gamma * nxt * live - self.buf_val[t]
                last = delta + cfg.gamma * cfg.gae_lambda * live * last
                advantages[t] = last
            returns = advantages + self.buf_val
        b_obs = self.buf_obs.reshape(cfg.batch_size, -1)
        b_act = self.buf_act.reshape(cfg.batch_size, -1)
        b_logp, b_adv, b_ret, b_val = (x.reshape(-1) for x in (self.buf_logp, advantages, returns, self.buf_val))
        size = cfg.batch_size // cfg.n_minibatches
        stats = {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0, "approx_kl": 0.0, "clip_fraction": 0.0}
        generator = torch.Generator().manual_seed(int(self.rng.integers(2**62)))
        for _ in range(cfg.n_epochs):
            order = torch.randperm(cfg.batch_size, generator=generator).to(self.device)
            for start in range(0, cfg.batch_size, size):
                idx = order[start : start + size]
                values, logp, entropy = policy.evaluate_actions(b_obs[idx], b_act[idx])
                adv = b_adv[idx]
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                ratio = torch.exp(logp - b_logp[idx])
                surrogate = torch.min(adv * ratio, adv * torch.clamp(ratio, 1 - cfg.clip_range, 1 + cfg.clip_range))
                policy_loss = -surrogate.mean()
                value_loss = torch.nn.functional.mse_loss(b_ret[idx], values.flatten())
                entropy_loss = -entropy.mean()
                loss = policy_loss + cfg.ent_coef * entropy_loss + cfg.vf_coef * value_loss
                policy.optimizer.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(policy.parameters(), cfg.max_grad_norm)
                policy.optimizer.step()
                with torch.no_grad():
                    log_ratio = logp - b_logp[idx]
                    stats["approx_kl"] += float(((ratio - 1) - log_ratio).mean())
                    stats["clip_fraction"] += float(((ratio - 1).abs() > cfg.clip_range).float().mean())
                stats["policy_loss"] += policy_loss.item()
                stats["value_loss"] += value_loss.item()
                stats["entropy"] += -entropy_loss.item()
        steps = cfg.n_epochs * cfg.n_minibatches
        out = {k: v / steps for k, v in stats.items()}
        out["learning_rate"] = lr
        out["explained_variance"] = float(1 - torch.var(b_ret - b_val) / (torch.var(b_ret) + 1e-12))
        self.timing["update_s"] += time.perf_counter() - t0
        self.state.update += 1
        return out

    # -------------------------------------------------------------- checkpoints
    def save_state(self, path: Path) -> None:
        """Everything :meth:`load_state` needs to continue bit for bit (a file this trainer trusts: its own)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        blob = {
            "policy": self.policy.state_dict(), "optimizer": self.policy.optimizer.state_dict(),
            "env": pickle.dumps(self.env), "normalizer": pickle.dumps(self.normalizer),
            "obs": self.obs, "returns": self.returns, "rng": self.rng.bit_generator.state,
            "torch_rng": torch.get_rng_state(), "state": self.state, "config": dataclasses.asdict(self.config),
        }
        tmp = path.with_suffix(".tmp")
        torch.save(blob, tmp)
        tmp.replace(path)

    def load_state(self, path: Path) -> None:
        """Continue from :meth:`save_state`'s file."""
        blob = torch.load(path, map_location=self.device, weights_only=False)
        if blob["config"] != dataclasses.asdict(self.config):
            raise ConfigError(f"{path}: the run was started with other hyperparameters; start a new run (or pass the same)")
        self.policy.load_state_dict(blob["policy"])
        self.policy.optimizer.load_state_dict(blob["optimizer"])
        self.env.close()
        self.env = pickle.loads(blob["env"])
        self.normalizer = pickle.loads(blob["normalizer"])
        self.obs, self.returns = blob["obs"], blob["returns"]
        self.rng.bit_generator.state = blob["rng"]
        torch.set_rng_state(blob["torch_rng"])
        self.state = blob["state"]

    def save_policy(self, folder: Path) -> None:
        """``model.zip`` + ``vecnormalize.pkl`` in ``folder``, as ``PPO.load`` and the leaderboard read them."""
        folder.mkdir(parents=True, exist_ok=True)
        self.model.num_timesteps = self.state.global_step
        self.model.save(folder / "model.zip")
        self.normalizer.vecnormalize(self.env_id).save(str(folder / "vecnormalize.pkl"))


# ----------------------------------------------------------------------------- run


def _rate(values: deque) -> float | None:
    return float(np.mean(values)) if values else None


def train_fast(args: Any) -> Path:
    """``python -m baselines.rl.train --algo fast-ppo``: run or resume one run; returns its folder."""
    from baselines.rl.envs import check_env_id
    from baselines.rl.imitation import hardware
    from baselines.rl.train import git_commit, package_versions, run_name, tensorboard_available

    check_env_id(args.env)
    config = load_config(args.env, args.hyperparams, Path(args.hyperparams_file) if args.hyperparams_file else None)
    if args.n_envs is not None:
        config = dataclasses.replace(config, num_envs=args.n_envs)
    total = args.timesteps or default_timesteps(args.env)
    torch.set_num_threads(args.torch_threads)
    torch.manual_seed(args.seed)
    run_dir = Path(args.out) / run_name(args)
    state_path = run_dir / "checkpoints" / STATE_FILE
    if run_dir.exists() and not args.resume and (run_dir / "training.json").exists():
        raise ConfigError(f"{run_dir} holds a run already: pass --resume to continue it, or another --out / --run-name")
    trainer = FastPPO(args.env, config, args.seed, args.device)
    if args.resume and state_path.is_file():
        trainer.load_state(state_path)
    run_dir.mkdir(parents=True, exist_ok=True)
    writer = None
    if args.tensorboard and tensorboard_available():
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(run_dir / "tensorboard"))
    progress_path = run_dir / PROGRESS_FILE
    fields = ["update", "timesteps", "wall_time_s", "steps_per_s", "success_rate", "collision_rate", "ep_return_mean",
              "policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction", "explained_variance", "learning_rate",
              "eval_success_rate", "eval_collision_rate", "env_share", "forward_share", "update_share"]
    new_file = not progress_path.exists() or trainer.state.update == 0
    csv_file = open(progress_path, "w" if new_file else "a", newline="", encoding="utf-8")
    out = csv.DictWriter(csv_file, fieldnames=fields)
    if new_file:
        out.writeheader()
    record = {
        "algorithm": ALGO, "sb3_class": "PPO", "env_id": args.env, "seed": args.seed, "run_name": run_dir.name,
        "observation_format": "flat", "train_seed_set": "train", "eval_seed_set": "validation", "total_timesteps": total,
        "n_envs": config.num_envs, "hyperparameters": dataclasses.asdict(config), "torch_threads": args.torch_threads,
        "device": str(trainer.device), "package_versions": package_versions(), "git_commit": git_commit(),
        "hardware": hardware(), "status": "running",
    }
    bar = None
    if args.progress_bar:
        from tqdm import tqdm

        bar = tqdm(total=total, initial=trainer.state.global_step, unit="step", unit_scale=True, dynamic_ncols=True)
    start_wall, start_step, last_ckpt = time.perf_counter(), trainer.state.global_step, trainer.state.global_step
    wall_before = trainer.state.wall_time_s
    eval_every = args.eval_freq
    last_eval = trainer.state.global_step
    try:
        while trainer.state.global_step < total:
            trainer.collect()
            losses = trainer.update(max(0.0, 1.0 - trainer.state.global_step / total))
            elapsed = time.perf_counter() - start_wall
            trainer.state.wall_time_s = wall_before + elapsed
            sps = (trainer.state.global_step - start_step) / max(elapsed, 1e-9)
            row = {"update": trainer.state.update, "timesteps": trainer.state.global_step,
                   "wall_time_s": round(trainer.state.wall_time_s, 3), "steps_per_s": round(sps, 1),
                   "success_rate": _rate(trainer.state.recent_success), "collision_rate": _rate(trainer.state.recent_collision),
                   "ep_return_mean": _rate(trainer.state.recent_return), **losses}
            busy = sum(trainer.timing.values()) or 1.0
            row.update({f"{k[:-2]}_share": round(v / busy, 3) for k, v in trainer.timing.items()})
            if eval_every and trainer.state.global_step - last_eval >= eval_every:
                last_eval = trainer.state.global_step
                ev = evaluate_native(trainer.model, trainer.normalizer, args.env, args.n_eval_episodes)
                row["eval_success_rate"], row["eval_collision_rate"] = ev["success_rate"], ev["collision_rate"]
                if ev["success_rate"] > trainer.state.best_success:
                    trainer.state.best_success = ev["success_rate"]
                    trainer.save_policy(run_dir / "best")
                    (run_dir / "best" / "best.json").write_text(json.dumps({"timesteps": trainer.state.global_step, **ev}, indent=1))
            out.writerow({k: row.get(k) for k in fields})
            csv_file.flush()
            if writer is not None:
                for key, value in row.items():
                    if isinstance(value, (int, float)) and key not in ("update", "timesteps"):
                        writer.add_scalar(key, value, trainer.state.global_step)
            if bar is not None:
                bar.update(trainer.config.batch_size)
                sr = row["success_rate"]
                bar.set_postfix(sps=f"{sps:,.0f}", success="-" if sr is None else f"{sr:.0%}")
            if args.checkpoint_freq and trainer.state.global_step - last_ckpt >= args.checkpoint_freq:
                last_ckpt = trainer.state.global_step
                trainer.save_state(state_path)
    except KeyboardInterrupt:
        trainer.save_state(state_path)
        record["status"] = "interrupted"
        raise
    finally:
        csv_file.close()
        if bar is not None:
            bar.close()
        if writer is not None:
            writer.close()
        elapsed = time.perf_counter() - start_wall
        record.update({"timesteps": trainer.state.global_step, "wall_time_s": round(trainer.state.wall_time_s, 3),
                       "steps_per_second": round((trainer.state.global_step - start_step) / max(elapsed, 1e-9), 1),
                       "time_shares": {k: round(v, 3) for k, v in trainer.timing.items()}})
        if record["status"] == "running":
            record["status"] = "finished" if trainer.state.global_step >= total else "stopped"
        (run_dir / "training.json").write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
    trainer.save_state(state_path)
    trainer.save_policy(run_dir)
    if eval_every and not (run_dir / "best" / "model.zip").exists():
        trainer.save_policy(run_dir / "best")
    return run_dir
