"""Imitation of the analytic reference: behaviour cloning and DAgger on SB3's PPO policy.

    python -m baselines.rl.imitation --method bc --seed 1                # 200 expert episodes, BC
    python -m baselines.rl.imitation --method dagger --seed 1 --rounds 4 # BC, then 4 DAgger rounds

The expert is :class:`baselines.mca_analytic.MCAPolicy` with its defaults. It reads the flat
observation that every policy gets (``observation_format="flat"``, no privileged input) and
returns the normalized action in [-1, 1]^2 (speed, steering). Demonstrations and rollouts run
on ``train`` layouts; each round is evaluated on the first ``--n-eval-episodes`` layouts of
the ``validation`` suite; the ``test`` suite is never used.

The learner is the ``ActorCriticPolicy`` of an SB3 ``PPO`` built from
``hyperparams/ppo.yml`` (MlpPolicy, the same ``net_arch``, activation and ``log_std_init``;
``--hyperparams KEY=VALUE`` overrides as in ``baselines.rl.train``), so the saved model can be
fine-tuned with PPO later. Its loss (``--loss``):

- ``nll`` (default): the negative log-likelihood of the expert's action under the policy's
  diagonal Gaussian. For a state-independent std its gradient on the mean is the mean-squared
  error's, scaled by 1/sigma^2, so the mean converges to the same regression; it also fits
  ``log_std`` to the residual spread, so the stochastic policy PPO starts from is calibrated
  instead of keeping ``log_std_init``. Actions are not squashed (SB3 clips them to [-1, 1]),
  so expert actions on the bounds have a finite likelihood.
- ``mse``: regression of the Gaussian's mean on the expert's action (``log_std`` unchanged).

Each step's loss is weighted by ``--avoid-weight`` where the expert's controller is avoiding an
obstacle ('avoid' or 'recover', ``MCAPolicy.last_modes``) and by 1 where it is reaching the
waypoint ('target'); the loss is the weighted mean.

Observation normalization is what ``mca-leaderboard`` applies to ``sb3:ppo:RUN/model.zip``: a
``VecNormalize`` (settings from the YAML: ``clip_obs`` 10, ``epsilon`` 1e-8) saved as
``vecnormalize.pkl`` beside the model. Its observation statistics are the mean and variance of
the aggregated dataset's raw observations, recomputed before each training round, and the
network is trained on ``VecNormalize.normalize_obs`` of them, the very transform the
leaderboard applies before ``predict``.

DAgger (Ross et al., 2011): round 0 is BC on ``--demos`` expert episodes; each of the
``--rounds`` rounds rolls out the current learner (deterministic) for ``--round-episodes``
episodes, executing the expert's action instead with probability
beta_k = ``--beta`` * ``--beta-decay`` ** (k - 1) in round k >= 1 (the default decay 0 mixes the
expert in round 1 only), labels every visited observation with the expert's action, adds them
to the dataset and trains on the whole aggregate (warm start from the previous round's
weights). Every collected step is one expert query (the expert labels every step, executed or not).

A run writes ``<out>/<env>__<method>__s<seed>/``:

- ``model.zip``, ``vecnormalize.pkl``: the last round's learner;
- ``rounds/<k>/``: round k's learner and the steps it collected (``data.npz``);
- ``best/``: the round with the highest validation success (then fewest collisions, then the
  later round), with ``best.json`` saying which (what ``baselines.rl.ship`` ships);
- ``curves.csv``: the learning curves, one row per round (cumulative env steps, expert
  queries and wall time; validation success, collisions, timeouts and RMS steering rate);
- ``training.json``: expert, expert queries, env steps, rounds, wall time, the per-round
  history, hyperparameters, versions.

The env-specific parts (the collection envs, the expert, the validation) are a :class:`Family`:
:data:`WAYPOINT` here, the formation followers' in ``baselines.rl.imitation_formation``.

Rerunning the same command continues a stopped run from its last finished round (a larger
``--rounds`` extends a finished DAgger run); every round draws its layouts and random numbers
from (seed, round), so a resumed run ends with the same weights as an uninterrupted one.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from baselines.rl import config as cfg
from baselines.rl.config import ConfigError

EXPERT = "baselines.mca_analytic:MCAPolicy"
"""Import path of the expert, recorded in ``training.json``."""

METHODS = ("bc", "dagger")
VEC_ENVS = ("dummy", "native")
LOSSES = ("nll", "mse")
AVOID_MODES = ("avoid", "recover")
"""Expert controllers whose steps get ``--avoid-weight``."""
CAN_CHANGE_ON_RESUME = ("rounds", "verbose", "torch_threads")
"""Arguments a rerun may change; any other difference from the stopped run is an error."""
CURVE_FIELDS = (
    "round", "env_steps", "expert_queries", "wall_time_s", "dataset_size", "beta", "loss_after",
    "val_episodes", "val_success_rate", "val_collision_rate", "val_timeout_rate", "val_steering_rate_rms_rad_s",
    "val_formation_error_rms_m",
)
"""Columns of ``curves.csv`` (env steps, expert queries and wall time are cumulative; the formation
error is empty for single-vehicle runs)."""


@dataclass
class ImitationArgs:
    """Arguments of ``python -m baselines.rl.imitation`` (one flag per field, ``--kebab-case``)."""

    method: str = "dagger"
    """bc (behaviour cloning on expert demonstrations) or dagger (BC, then DAgger rounds)."""
    seed: int = 1
    """Seed of the run (torch, numpy, the train layouts drawn); part of the run name."""
    env: str = "MCAWaypoint-v0"
    """An MCAWaypoint environment id (the expert needs its observation layout)."""
    demos: int = 200
    """Expert episodes on train layouts (BC's dataset; DAgger's round 0)."""
    rounds: int = 4
    """DAgger rounds after round 0 (ignored by bc)."""
    round_episodes: int = 50
    """Learner episodes per DAgger round."""
    beta: float = 0.5
    """Probability of executing the expert's action instead of the learner's in DAgger round 1 (0: pure learner)."""
    beta_decay: float = 0.0
    """Round k >= 1 executes the expert with probability beta * beta_decay**(k-1) (0: round 1 only)."""
    avoid_weight: float = 1.0
    """Loss weight of the steps where the expert avoids an obstacle ('avoid', 'recover'); 'target' steps weigh 1."""
    max_steps: int | None = None
    """Cap on the env steps of one collection (the demos, each round); default: none, whole episodes."""
    epochs: int = 10
    """Passes over the (aggregated) dataset per training round."""
    batch_size: int = 256
    """Minibatch size of the supervised loss."""
    learning_rate: float = 1.0e-3
    """Adam learning rate of the supervised loss."""
    loss: str = "nll"
    """nll (log-likelihood of the expert's action) or mse (regression of the mean action)."""
    n_envs: int = 8
    """Env copies stepped together during collection."""
    vec_env: str = "dummy"
    """Collection envs: dummy (pymunk env copies) or native (the batched core, mca_gym.batched: same layouts, observations equal up to contacts); validation always plays the pymunk env."""
    n_eval_episodes: int = 20
    """Validation layouts (the first N of the validation suite) evaluated after each round; 0 disables."""
    hyperparams: list[str] = field(default_factory=list)
    """Overrides KEY=VALUE of hyperparams/ppo.yml (e.g. policy_kwargs.net_arch=[16]), as in baselines.rl.train."""
    out: str = "runs"
    """Folder under which the run folder is created."""
    run_name: str | None = None
    """Name of the run folder. Default: ENV__METHOD__sSEED."""
    torch_threads: int = 1
    """torch.set_num_threads."""
    verbose: int = 1
    """0 silent, 1 one line per round."""


def check_args(args: ImitationArgs) -> None:
    """ValueError (ConfigError) naming the first bad field."""
    from baselines.rl.envs import check_env_id, is_mca_env

    if args.method not in METHODS:
        raise ConfigError(f"--method must be one of {list(METHODS)}, got {args.method!r}")
    if args.loss not in LOSSES:
        raise ConfigError(f"--loss must be one of {list(LOSSES)}, got {args.loss!r}")
    if args.vec_env not in VEC_ENVS:
        raise ConfigError(f"--vec-env must be one of {list(VEC_ENVS)}, got {args.vec_env!r}")
    check_env_id(args.env)
    if not is_mca_env(args.env):
        raise ConfigError(f"--env must be an MCAWaypoint environment (the expert reads its observation layout), got {args.env!r}")
    for name in ("demos", "round_episodes", "epochs", "batch_size", "n_envs", "torch_threads"):
        if getattr(args, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    for name in ("rounds", "n_eval_episodes"):
        if getattr(args, name) < 0:
            raise ConfigError(f"--{name.replace('_', '-')} must be >= 0, got {getattr(args, name)}")
    if args.max_steps is not None and args.max_steps < 1:
        raise ConfigError(f"--max-steps must be >= 1, got {args.max_steps}")
    for name in ("beta", "beta_decay"):
        if not 0.0 <= getattr(args, name) <= 1.0:
            raise ConfigError(f"--{name.replace('_', '-')} must be in [0, 1], got {getattr(args, name)}")
    if not (np.isfinite(args.avoid_weight) and args.avoid_weight > 0.0):
        raise ConfigError(f"--avoid-weight must be a finite number > 0, got {args.avoid_weight}")
    if not args.learning_rate > 0.0:
        raise ConfigError(f"--learning-rate must be > 0, got {args.learning_rate}")


def run_name(args: ImitationArgs) -> str:
    """``<env>__<method>__s<seed>`` unless ``--run-name`` is given."""
    return args.run_name or f"{args.env}__{args.method}__s{args.seed}"


def round_beta(args: ImitationArgs, k: int) -> float:
    """Probability of executing the expert's action in round ``k`` (1 for the demonstrations, k = 0)."""
    return 1.0 if k == 0 else args.beta * args.beta_decay ** (k - 1)


def round_seed(seed: int, k: int) -> int:
    """Seed of the train-layout draw of round ``k`` (env copy i gets this + i): seed + 1000 k."""
    return seed + 1000 * k


# ------------------------------------------------------------------- dataset
@dataclass
class Dataset:
    """Aggregated (raw observation, expert action) pairs, and whether the expert was avoiding an obstacle."""

    obs: np.ndarray
    actions: np.ndarray
    avoiding: np.ndarray | None = None
    """(N,) bool: the expert's controller was 'avoid' or 'recover'; None: all False."""

    def __post_init__(self) -> None:
        if self.avoiding is None:
            self.avoiding = np.zeros(len(self.obs), bool)

    @classmethod
    def empty(cls, obs_dim: int, act_dim: int) -> "Dataset":
        return cls(np.zeros((0, obs_dim), np.float32), np.zeros((0, act_dim), np.float32), np.zeros(0, bool))

    def __len__(self) -> int:
        return len(self.obs)

    def extend(self, other: "Dataset") -> None:
        """Append ``other``'s pairs (DAgger's aggregation)."""
        self.obs = np.concatenate([self.obs, other.obs])
        self.actions = np.concatenate([self.actions, other.actions])
        self.avoiding = np.concatenate([self.avoiding, other.avoiding])

    def weights(self, avoid_weight: float) -> np.ndarray:
        """Per-step loss weights: ``avoid_weight`` where the expert avoided, 1 elsewhere."""
        return np.where(self.avoiding, np.float32(avoid_weight), np.float32(1.0)).astype(np.float32)

    def save(self, path: Path) -> None:
        """Write ``obs``, ``actions``, ``avoiding`` to ``path`` (.npz, atomically)."""
        tmp = path.with_name(path.stem + ".tmp.npz")
        np.savez(tmp, obs=self.obs, actions=self.actions, avoiding=self.avoiding)
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> "Dataset":
        with np.load(path) as z:
            return cls(z["obs"], z["actions"], z["avoiding"])


@dataclass
class Collection:
    """What one collection visited: the labelled steps and its counts."""

    data: Dataset
    episodes: int
    env_steps: int
    expert_queries: int
    expert_executed: int


def collect(
    venv,
    expert,
    learner: Callable[[np.ndarray], np.ndarray] | None,
    episodes: int,
    beta: float = 1.0,
    max_steps: int | None = None,
    rng: np.random.Generator | None = None,
) -> Collection:
    """Step ``venv`` (raw flat observations) until ``episodes`` episodes end (or ``max_steps`` steps).

    Every visited observation is labelled with ``expert.predict`` (and its controller from
    ``expert.last_modes``); the executed action is the expert's with probability ``beta`` (per
    step and copy), else ``learner(obs)``'s (``learner=None``: always the expert's). The venv
    is reset first.
    """
    rng = rng if rng is not None else np.random.default_rng()
    obs_list, act_list, avoid_list = [], [], []
    done_episodes = steps = executed = 0
    obs = venv.reset()
    while done_episodes < episodes and (max_steps is None or steps < max_steps):
        labels, _ = expert.predict(obs)
        labels = np.asarray(labels, dtype=np.float32).reshape(len(obs), -1)
        obs_list.append(np.array(obs, dtype=np.float32))
        act_list.append(labels)
        avoid_list.append(np.array([mode in AVOID_MODES for mode in expert.last_modes], dtype=bool))
        if learner is None or beta >= 1.0:
            action, use_expert = labels, np.ones(len(obs), bool)
        else:
            use_expert = rng.random(len(obs)) < beta
            action = np.where(use_expert[:, None], labels, learner(obs))
        executed += int(use_expert.sum())
        obs, _, dones, _ = venv.step(action)
        steps += len(labels)
        done_episodes += int(np.sum(dones))
    data = Dataset(np.concatenate(obs_list), np.concatenate(act_list), np.concatenate(avoid_list))
    return Collection(data, done_episodes, steps, steps, executed)


# ------------------------------------------------------------------ learning
def make_learner(venv, params: dict[str, Any], seed: int):
    """A PPO model of the hyperparameters ``params`` on ``VecNormalize(venv)``; its policy is the learner.

    The VecNormalize keeps the YAML's settings (so PPO fine-tuning can go on from the saved
    file); the collection steps the raw ``venv``, so only :func:`set_obs_statistics` sets its statistics.
    """
    from stable_baselines3 import PPO

    from baselines.rl.envs import normalize

    norm = cfg.normalize_settings(params) or {"norm_obs": True, "norm_reward": False, "gamma": float(params.get("gamma", 0.99))}
    vn = normalize(venv, norm, training=True)
    return PPO(env=vn, seed=seed, verbose=0, device="cpu", **cfg.algo_kwargs(params, venv.action_space))


def set_obs_statistics(vn, obs: np.ndarray) -> None:
    """Set the VecNormalize observation mean/variance to those of ``obs`` (the raw dataset)."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    rms = RunningMeanStd(shape=vn.observation_space.shape)
    rms.update(np.asarray(obs, dtype=np.float64))
    vn.obs_rms = rms


def learner_actions(model, obs: np.ndarray) -> np.ndarray:
    """The deterministic, clipped action of the model for raw observations, as the leaderboard computes it."""
    action, _ = model.predict(model.get_vec_normalize_env().normalize_obs(obs), deterministic=True)
    return np.asarray(action, dtype=np.float32)


def imitation_loss(policy, obs, actions, loss: str = "nll", weights=None):
    """Mean loss on normalized observations (torch tensors): ``-log pi(a|o)`` (nll) or ``|mu(o) - a|^2`` (mse).

    ``weights`` (N,): the weighted mean sum(w l) / sum(w) instead.
    """
    dist = policy.get_distribution(obs)
    if loss == "nll":
        per_step = -dist.log_prob(actions)
    else:
        per_step = ((dist.distribution.mean - actions) ** 2).sum(dim=1)
    if weights is None:
        return per_step.mean()
    return (per_step * weights).sum() / weights.sum()


def dataset_loss(model, data: Dataset, loss: str = "nll", avoid_weight: float = 1.0) -> float:
    """The (weighted) imitation loss over the whole dataset, with the model's current normalization."""
    import torch

    obs = torch.as_tensor(model.get_vec_normalize_env().normalize_obs(data.obs), dtype=torch.float32)
    weights = None if avoid_weight == 1.0 else torch.as_tensor(data.weights(avoid_weight))
    with torch.no_grad():
        return float(imitation_loss(model.policy, obs, torch.as_tensor(data.actions), loss, weights))


def fit(
    model, data: Dataset, epochs: int, batch_size: int, learning_rate: float, loss: str,
    rng: np.random.Generator, avoid_weight: float = 1.0,
) -> float:
    """Train the policy on ``data`` (observation statistics recomputed first); returns the final dataset loss."""
    import torch

    vn = model.get_vec_normalize_env()
    set_obs_statistics(vn, data.obs)
    obs = torch.as_tensor(vn.normalize_obs(data.obs), dtype=torch.float32)
    actions = torch.as_tensor(data.actions, dtype=torch.float32)
    weights = None if avoid_weight == 1.0 else torch.as_tensor(data.weights(avoid_weight))
    policy = model.policy
    policy.set_training_mode(True)
    optimizer = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    for _ in range(epochs):
        order = torch.as_tensor(rng.permutation(len(data)))
        for start in range(0, len(data), batch_size):
            idx = order[start : start + batch_size]
            value = imitation_loss(policy, obs[idx], actions[idx], loss, None if weights is None else weights[idx])
            optimizer.zero_grad()
            value.backward()
            optimizer.step()
    policy.set_training_mode(False)
    return dataset_loss(model, data, loss, avoid_weight)


# ---------------------------------------------------------------- validation
def validate(act: Callable[[np.ndarray], np.ndarray], env_id: str, layouts: Sequence[int], env_kwargs: dict | None = None) -> dict[str, Any]:
    """Play one episode per validation layout (all in step).

    Returns the success, collision and timeout rates, the mean over episodes of the RMS steering
    rate (the leaderboard's ``steering_rate_rms_rad_s``), the env steps played, and the
    per-episode outcomes (``episode_success``, ``episode_collision``,
    ``episode_steering_rate_rms_rad_s``, in layout order) for CIs over seeds and layouts.
    """
    import gymnasium as gym

    from baselines.rl.envs import EVAL_SEED_SET, env_kwargs_for
    from mca_gym.evaluation.metrics import rms, steering_rate

    kwargs = env_kwargs_for(env_id, EVAL_SEED_SET, env_kwargs)
    envs = [gym.make(env_id, **kwargs) for _ in layouts]
    obs, steering = [], []
    for env, s in zip(envs, layouts):
        o, info = env.reset(options={"layout_seed": int(s)})
        obs.append(o)
        steering.append([float(info["steering"])])
    active = list(range(len(envs)))
    success, collision, steps = [False] * len(envs), [False] * len(envs), 0
    while active:
        actions = act(np.stack([obs[i] for i in active]))
        still = []
        for i, a in zip(active, actions):
            obs[i], _, terminated, truncated, info = envs[i].step(a)
            steering[i].append(float(info["steering"]))
            steps += 1
            if terminated or truncated:
                success[i], collision[i] = bool(info.get("is_success")), bool(info.get("collision"))
            else:
                still.append(i)
        active = still
    rates = [rms(steering_rate(np.array(g), env.unwrapped.control_period)) for g, env in zip(steering, envs)]
    for env in envs:
        env.close()
    return validation_summary(success, collision, rates, steps)


def validation_summary(success: Sequence[bool], collision: Sequence[bool], rates: Sequence[float], env_steps: int) -> dict[str, Any]:
    """The figures of :func:`validate` from the per-episode outcomes and RMS steering rates."""
    n = len(success)
    return {
        "episodes": n,
        "success_rate": sum(success) / n,
        "collision_rate": sum(collision) / n,
        "timeout_rate": sum(not (s or c) for s, c in zip(success, collision)) / n,
        "steering_rate_rms_rad_s": float(np.mean(rates)),
        "env_steps": env_steps,
        "episode_success": list(success),
        "episode_collision": list(collision),
        "episode_steering_rate_rms_rad_s": [float(r) for r in rates],
    }


# ------------------------------------------------------------ run folder
def hardware() -> dict[str, Any]:
    """The machine that trains: CPU model, CPU count, torch device (training runs on the CPU)."""
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            names = [line.split(":", 1)[1].strip() for line in f if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return {"cpu": cpu, "cpu_count": os.cpu_count(), "device": "cpu"}


def curve_row(row: dict[str, Any]) -> dict[str, Any]:
    """The ``curves.csv`` row of one round's history entry (validation columns empty without validation)."""
    val = row.get("validation") or {}
    out = {
        "round": row["round"],
        "env_steps": row["cumulative_env_steps"],
        "expert_queries": row["cumulative_expert_queries"],
        "wall_time_s": row["wall_time_s"],
        "dataset_size": row["dataset_size"],
        "beta": row["beta"],
        "loss_after": row["loss_after"],
    }
    for key in ("episodes", "success_rate", "collision_rate", "timeout_rate", "steering_rate_rms_rad_s", "formation_error_rms_m"):
        out[f"val_{key}"] = val.get(key, "")
    return out


def write_curves(path: Path, history: Sequence[dict[str, Any]]) -> None:
    """Write ``curves.csv`` (columns :data:`CURVE_FIELDS`) from the round history, atomically."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CURVE_FIELDS)
        writer.writeheader()
        for row in history:
            writer.writerow(curve_row(row))
    tmp.replace(path)


def read_curves(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a ``curves.csv`` as float arrays (NaN where a round has no validation)."""
    with open(path, encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) if r.get(k) not in (None, "") else np.nan for r in rows]) for k in CURVE_FIELDS}


def best_round(history: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """The round with the highest validation success, then fewest collisions, then the latest; None without validation."""
    scored = [r for r in history if r.get("validation")]
    if not scored:
        return None
    return max(scored, key=lambda r: (r["validation"]["success_rate"], -r["validation"]["collision_rate"], r["round"]))


def _check_resume(record: dict[str, Any], args: ImitationArgs, run_dir: Path) -> None:
    """ConfigError unless the stopped run in ``run_dir`` was started with the same arguments (but :data:`CAN_CHANGE_ON_RESUME`)."""
    before = record.get("args") or {}
    now = dataclasses.asdict(args)
    for key, value in now.items():
        if key in CAN_CHANGE_ON_RESUME or key in ("out", "run_name"):
            continue
        if before.get(key, value) != value:
            raise ConfigError(
                f"--{key.replace('_', '-')} is {value!r} but {run_dir} was started with {before.get(key)!r}; "
                "rerun with the same arguments to continue it, or choose another --out/--run-name"
            )


def _resume(run_dir: Path, record: dict[str, Any], args: ImitationArgs, model, data: Dataset) -> list[dict[str, Any]]:
    """Load the finished rounds of a stopped run into ``model`` and ``data``; returns their history."""
    history = list(record.get("round_history") or [])
    for row in history:
        data.extend(Dataset.load(run_dir / "rounds" / str(row["round"]) / "data.npz"))
    if history:
        model.set_parameters(str(run_dir / "rounds" / str(history[-1]["round"]) / "model.zip"), exact_match=True, device="cpu")
        set_obs_statistics(model.get_vec_normalize_env(), data.obs)
    return history


def _save_round(run_dir: Path, model, got: Collection, k: int, history: Sequence[dict[str, Any]]) -> None:
    """Write round k's learner and steps to ``rounds/<k>/``, the learner to the run folder, ``best/`` and ``curves.csv``."""
    from baselines.rl.callbacks import save_model_and_stats, write_json

    folder = run_dir / "rounds" / str(k)
    save_model_and_stats(model, folder)
    got.data.save(folder / "data.npz")
    save_model_and_stats(model, run_dir)
    best = best_round(history)
    if best is not None and best["round"] == k:
        (run_dir / "best").mkdir(exist_ok=True)
        for name in ("model.zip", "vecnormalize.pkl"):
            shutil.copyfile(folder / name, run_dir / "best" / name)
        write_json(run_dir / "best" / "best.json", {
            "round": k,
            "criterion": "validation success rate, then fewest collisions, then the later round",
            "validation": {k: v for k, v in best["validation"].items() if not k.startswith("episode_")},
            "cumulative_env_steps": best["cumulative_env_steps"],
            "cumulative_expert_queries": best["cumulative_expert_queries"],
            "wall_time_s": best["wall_time_s"],
        })
    write_curves(run_dir / "curves.csv", history)


# ---------------------------------------------------------------------- run
@dataclass(frozen=True)
class Family:
    """The env-specific parts of a run; :func:`train` does the rest (rounds, fitting, files).

    :data:`WAYPOINT` is the MCAWaypoint family's; ``baselines.rl.imitation_formation`` has the
    formation followers'. ``env_kwargs`` are the YAML's ``env_kwargs``.
    """

    expert: str
    """Import path of the expert, recorded in ``training.json``."""
    check: Callable[[ImitationArgs], None]
    """ConfigError naming the first bad field."""
    make_venv: Callable[[ImitationArgs, dict], Any]
    """(args, env_kwargs) -> an SB3 VecEnv of raw flat observations on train layouts."""
    make_expert: Callable[[ImitationArgs, dict], Any]
    """(args, env_kwargs) -> the expert: batched ``predict(obs)`` and ``last_modes``."""
    validate: Callable[..., dict[str, Any]]
    """(act, env_id, layouts, env_kwargs) -> the validation figures of :func:`validate`."""
    agents_per_episode: Callable[[dict], int] = lambda env_kwargs: 1
    """Vector-env entries one episode occupies (its followers); episode counts are in episodes."""
    record: dict[str, Any] = field(default_factory=dict)
    """Extra fields of ``training.json`` (e.g. the expert's settings)."""


def _waypoint_venv(args: ImitationArgs, env_kwargs: dict):
    from baselines.rl import envs as envs_mod

    return envs_mod.make_vec_env(args.env, args.n_envs, args.seed, envs_mod.TRAIN_SEED_SET, env_kwargs, args.vec_env)


def _waypoint_expert(args: ImitationArgs, env_kwargs: dict):
    import gymnasium as gym

    from baselines.mca_analytic import MCAPolicy
    from baselines.rl import envs as envs_mod

    expert_env = gym.make(args.env, **envs_mod.env_kwargs_for(args.env, envs_mod.TRAIN_SEED_SET, env_kwargs))
    expert = MCAPolicy.from_env(expert_env)
    expert_env.close()
    return expert


def train(args: ImitationArgs, family: Family | None = None) -> Path:
    """Run (or continue) BC or DAgger; writes the run folder described in the module docstring; returns it.

    ``family``: the env-specific parts (default :data:`WAYPOINT`).
    """
    family = family or WAYPOINT
    family.check(args)
    import torch

    from baselines.rl import envs as envs_mod
    from baselines.rl.callbacks import write_json
    from baselines.rl.train import git_commit, package_versions

    run_dir = Path(args.out) / run_name(args)
    n_rounds = 1 + (args.rounds if args.method == "dagger" else 0)
    previous = json.loads((run_dir / "training.json").read_text(encoding="utf-8")) if (run_dir / "training.json").exists() else None
    if previous is not None:
        _check_resume(previous, args, run_dir)
        if len(previous.get("round_history") or []) >= n_rounds:
            raise ConfigError(
                f"{run_dir} already has {len(previous['round_history'])} rounds; "
                "pass a larger --rounds to continue it, or choose another --out/--run-name"
            )
    torch.set_num_threads(args.torch_threads)
    torch.manual_seed(args.seed)
    run_dir.mkdir(parents=True, exist_ok=True)

    params = cfg.load_hyperparams("ppo", args.env, None, list(args.hyperparams))
    env_kwargs = params.get("env_kwargs") or {}
    venv = family.make_venv(args, env_kwargs)
    expert = family.make_expert(args, env_kwargs)
    agents = family.agents_per_episode(env_kwargs)
    model = make_learner(venv, params, args.seed)
    layouts = envs_mod.validation_layouts(args.n_eval_episodes) if args.n_eval_episodes > 0 else []

    record: dict[str, Any] = {
        "method": args.method,
        "algorithm": "ppo",
        "sb3_class": "PPO",
        "env_id": args.env,
        "seed": args.seed,
        "run_name": run_name(args),
        "policy_spec": f"sb3:ppo:{run_dir / 'model.zip'}",
        "model": "model.zip",
        "vecnormalize": "vecnormalize.pkl",
        "expert": family.expert,
        **family.record,
        "loss": args.loss,
        "observation_format": "flat",
        "train_seed_set": envs_mod.TRAIN_SEED_SET,
        "eval_seed_set": envs_mod.EVAL_SEED_SET,
        "eval_layouts": layouts,
        "hyperparameters": params,
        "args": dataclasses.asdict(args),
        "package_versions": package_versions(),
        "git_commit": git_commit(),
        "device": "cpu",
        "hardware": hardware(),
        "status": "running",
    }
    data = Dataset.empty(venv.observation_space.shape[0], venv.action_space.shape[0])
    history = _resume(run_dir, previous, args, model, data) if previous is not None else []
    if previous is not None:
        record["resumed_from_round"] = [*previous.get("resumed_from_round", []), len(history)]
    last = history[-1] if history else {}
    totals = {
        "env_steps": last.get("cumulative_env_steps", 0),
        "expert_queries": last.get("cumulative_expert_queries", 0),
        "eval_env_steps": sum((r.get("validation") or {}).get("env_steps", 0) for r in history),
    }
    wall = float(last.get("wall_time_s", 0.0))
    for k in range(len(history), n_rounds):
        started = time.time()
        rng = np.random.default_rng([args.seed, k])
        beta = round_beta(args, k)
        venv.seed(round_seed(args.seed, k))
        if k == 0:
            got = collect(venv, expert, None, args.demos * agents, max_steps=args.max_steps, rng=rng)
        else:
            got = collect(venv, expert, lambda o: learner_actions(model, o), args.round_episodes * agents, beta, args.max_steps, rng)
        data.extend(got.data)
        totals["env_steps"] += got.env_steps
        totals["expert_queries"] += got.expert_queries
        set_obs_statistics(model.get_vec_normalize_env(), data.obs)
        before = dataset_loss(model, data, args.loss, args.avoid_weight)
        after = fit(model, data, args.epochs, args.batch_size, args.learning_rate, args.loss, rng, args.avoid_weight)
        row: dict[str, Any] = {
            "round": k,
            "beta": beta,
            "episodes": got.episodes // agents,
            "env_steps": got.env_steps,
            "expert_queries": got.expert_queries,
            "expert_actions_executed": got.expert_executed,
            "avoiding_steps": int(got.data.avoiding.sum()),
            "dataset_size": len(data),
            "loss_before": before,
            "loss_after": after,
            "cumulative_env_steps": totals["env_steps"],
            "cumulative_expert_queries": totals["expert_queries"],
            "train_time_s": round(time.time() - started, 2),
        }
        if layouts:
            row["validation"] = family.validate(lambda o: learner_actions(model, o), args.env, layouts, env_kwargs)
            totals["eval_env_steps"] += row["validation"]["env_steps"]
        wall += time.time() - started
        row["wall_time_s"] = round(wall, 2)
        history.append(row)
        _save_round(run_dir, model, got, k, history)
        best = best_round(history)
        record.update(
            totals, rounds=k, round_history=history, dataset_size=len(data), wall_time_s=row["wall_time_s"],
            best_round=None if best is None else best["round"],
        )
        write_json(run_dir / "training.json", record)
        if args.verbose:
            val = row.get("validation", {})
            print(
                f"round {k}: {got.episodes // agents} episodes, {got.env_steps} steps, dataset {len(data)}, loss {before:.3f} -> {after:.3f}"
                + (f", validation success {val['success_rate']:.2f} collisions {val['collision_rate']:.2f}"
                   f" steering rate {val['steering_rate_rms_rad_s']:.3f} rad/s" if val else "")
                + f", {row['wall_time_s']:.0f} s",
                flush=True,
            )
    venv.close()
    record["status"] = "finished"
    write_json(run_dir / "training.json", record)
    return run_dir


WAYPOINT = Family(expert=EXPERT, check=check_args, make_venv=_waypoint_venv, make_expert=_waypoint_expert, validate=validate)
"""The MCAWaypoint family: :class:`baselines.mca_analytic.MCAPolicy` on the flat observation."""


# ---------------------------------------------------------------------- CLI
def build_parser(
    cls: type = ImitationArgs,
    prog: str = "python -m baselines.rl.imitation",
    description: str = "Behaviour cloning and DAgger of the analytic MCA on an SB3 PPO policy.",
) -> argparse.ArgumentParser:
    """One ``--kebab-case`` flag per field of ``cls`` (:class:`ImitationArgs` or a subclass; help from the docstrings)."""
    parser = argparse.ArgumentParser(prog=prog, description=description, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    helps = {k: v for c in reversed(cls.__mro__) if dataclasses.is_dataclass(c) for k, v in cfg.field_help(c).items()}
    types = {"int": int, "float": float, "str": str, "int | None": int, "str | None": str}
    for f in dataclasses.fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        kwargs: dict[str, Any] = {"dest": f.name, "default": default, "help": helps.get(f.name, "").replace("%", "%%")}
        if f.name == "hyperparams":
            kwargs.update(nargs="*", metavar="KEY=VALUE")
        else:
            kwargs["type"] = types[str(f.type)]
        if f.name in ("method", "loss", "vec_env"):
            kwargs["choices"] = list({"method": METHODS, "loss": LOSSES, "vec_env": VEC_ENVS}[f.name])
        parser.add_argument("--" + f.name.replace("_", "-"), **kwargs)
    return parser


def main(argv: Sequence[str] | None = None, family: Family | None = None, parser: argparse.ArgumentParser | None = None,
         cls: type = ImitationArgs) -> int:
    """Entry point (``family``, ``parser`` and ``cls``: another env family's CLI); exit 2 with one line on a bad argument."""
    parser = parser or build_parser()
    args = cls(**vars(parser.parse_args(argv)))
    try:
        run_dir = train(args, family)
    except ConfigError as exc:
        parser.error(str(exc))
    print(f"{run_dir}: evaluate with mca-leaderboard evaluate --env {args.env} --policy sb3:ppo:{run_dir / 'model.zip'} --suite validation")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
