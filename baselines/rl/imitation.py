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

Observation normalization is what ``mca-leaderboard`` applies to ``sb3:ppo:RUN/model.zip``: a
``VecNormalize`` (settings from the YAML: ``clip_obs`` 10, ``epsilon`` 1e-8) saved as
``vecnormalize.pkl`` beside the model. Its observation statistics are the mean and variance of
the aggregated dataset's raw observations, recomputed before each training round, and the
network is trained on ``VecNormalize.normalize_obs`` of them, the very transform the
leaderboard applies before ``predict``.

DAgger (Ross et al., 2011): round 0 is BC on ``--demos`` expert episodes; each of the
``--rounds`` rounds rolls out the current learner (deterministic) for ``--round-episodes``
episodes, in the first round executing the expert's action instead with probability
``--beta``, labels every visited observation with the expert's action, adds them to the
dataset and trains on the whole aggregate (warm start from the previous round's weights).
Every collected step is one expert query (the expert labels every step, executed or not).

A run writes ``<out>/<env>__<method>__s<seed>/``: ``model.zip``, ``vecnormalize.pkl`` and
``training.json`` (expert, expert queries, env steps, rounds, wall time, validation success
and collisions per round, hyperparameters, versions).
"""

from __future__ import annotations

import argparse
import dataclasses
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
LOSSES = ("nll", "mse")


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
    """Probability of executing the expert's action instead of the learner's in the first DAgger round (0: pure learner)."""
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
    if not 0.0 <= args.beta <= 1.0:
        raise ConfigError(f"--beta must be in [0, 1], got {args.beta}")
    if not args.learning_rate > 0.0:
        raise ConfigError(f"--learning-rate must be > 0, got {args.learning_rate}")


def run_name(args: ImitationArgs) -> str:
    """``<env>__<method>__s<seed>`` unless ``--run-name`` is given."""
    return args.run_name or f"{args.env}__{args.method}__s{args.seed}"


# ------------------------------------------------------------------- dataset
@dataclass
class Dataset:
    """Aggregated (raw observation, expert action) pairs."""

    obs: np.ndarray
    actions: np.ndarray

    @classmethod
    def empty(cls, obs_dim: int, act_dim: int) -> "Dataset":
        return cls(np.zeros((0, obs_dim), np.float32), np.zeros((0, act_dim), np.float32))

    def __len__(self) -> int:
        return len(self.obs)

    def extend(self, other: "Dataset") -> None:
        """Append ``other``'s pairs (DAgger's aggregation)."""
        self.obs = np.concatenate([self.obs, other.obs])
        self.actions = np.concatenate([self.actions, other.actions])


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

    Every visited observation is labelled with ``expert.predict``; the executed action is the
    expert's with probability ``beta`` (per step and copy), else ``learner(obs)``'s
    (``learner=None``: always the expert's). The venv is reset first.
    """
    rng = rng if rng is not None else np.random.default_rng()
    obs_list, act_list = [], []
    done_episodes = steps = executed = 0
    obs = venv.reset()
    while done_episodes < episodes and (max_steps is None or steps < max_steps):
        labels, _ = expert.predict(obs)
        labels = np.asarray(labels, dtype=np.float32).reshape(len(obs), -1)
        obs_list.append(np.array(obs, dtype=np.float32))
        act_list.append(labels)
        if learner is None or beta >= 1.0:
            action, use_expert = labels, np.ones(len(obs), bool)
        else:
            use_expert = rng.random(len(obs)) < beta
            action = np.where(use_expert[:, None], labels, learner(obs))
        executed += int(use_expert.sum())
        obs, _, dones, _ = venv.step(action)
        steps += len(labels)
        done_episodes += int(np.sum(dones))
    data = Dataset(np.concatenate(obs_list), np.concatenate(act_list))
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


def imitation_loss(policy, obs, actions, loss: str = "nll"):
    """Mean loss on normalized observations (torch tensors): ``-log pi(a|o)`` (nll) or ``|mu(o) - a|^2`` (mse)."""
    if loss == "nll":
        _, log_prob, _ = policy.evaluate_actions(obs, actions)
        return -log_prob.mean()
    mean = policy.get_distribution(obs).distribution.mean
    return ((mean - actions) ** 2).sum(dim=1).mean()


def dataset_loss(model, data: Dataset, loss: str = "nll") -> float:
    """The imitation loss over the whole dataset, with the model's current normalization."""
    import torch

    obs = torch.as_tensor(model.get_vec_normalize_env().normalize_obs(data.obs), dtype=torch.float32)
    with torch.no_grad():
        return float(imitation_loss(model.policy, obs, torch.as_tensor(data.actions), loss))


def fit(model, data: Dataset, epochs: int, batch_size: int, learning_rate: float, loss: str, rng: np.random.Generator) -> float:
    """Train the policy on ``data`` (observation statistics recomputed first); returns the final dataset loss."""
    import torch

    vn = model.get_vec_normalize_env()
    set_obs_statistics(vn, data.obs)
    obs = torch.as_tensor(vn.normalize_obs(data.obs), dtype=torch.float32)
    actions = torch.as_tensor(data.actions, dtype=torch.float32)
    policy = model.policy
    policy.set_training_mode(True)
    optimizer = torch.optim.Adam(policy.parameters(), lr=learning_rate)
    for _ in range(epochs):
        order = torch.as_tensor(rng.permutation(len(data)))
        for start in range(0, len(data), batch_size):
            idx = order[start : start + batch_size]
            value = imitation_loss(policy, obs[idx], actions[idx], loss)
            optimizer.zero_grad()
            value.backward()
            optimizer.step()
    policy.set_training_mode(False)
    return dataset_loss(model, data, loss)


# ---------------------------------------------------------------- validation
def validate(act: Callable[[np.ndarray], np.ndarray], env_id: str, layouts: Sequence[int], env_kwargs: dict | None = None) -> dict[str, Any]:
    """Play one episode per validation layout (all in step); success and collision rates, steps."""
    import gymnasium as gym

    from baselines.rl.envs import EVAL_SEED_SET, env_kwargs_for

    kwargs = env_kwargs_for(env_id, EVAL_SEED_SET, env_kwargs)
    envs = [gym.make(env_id, **kwargs) for _ in layouts]
    obs = [env.reset(options={"layout_seed": int(s)})[0] for env, s in zip(envs, layouts)]
    active = list(range(len(envs)))
    success, collision, steps = [False] * len(envs), [False] * len(envs), 0
    while active:
        actions = act(np.stack([obs[i] for i in active]))
        still = []
        for i, a in zip(active, actions):
            obs[i], _, terminated, truncated, info = envs[i].step(a)
            steps += 1
            if terminated or truncated:
                success[i], collision[i] = bool(info.get("is_success")), bool(info.get("collision"))
            else:
                still.append(i)
        active = still
    for env in envs:
        env.close()
    n = len(envs)
    return {"episodes": n, "success_rate": sum(success) / n, "collision_rate": sum(collision) / n, "env_steps": steps}


# ---------------------------------------------------------------------- run
def train(args: ImitationArgs) -> Path:
    """Run BC or DAgger; writes model.zip, vecnormalize.pkl and training.json; returns the run folder."""
    check_args(args)
    import torch

    from baselines.mca_analytic import MCAPolicy
    from baselines.rl import envs as envs_mod
    from baselines.rl.callbacks import save_model_and_stats, write_json
    from baselines.rl.train import git_commit, package_versions

    torch.set_num_threads(args.torch_threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    run_dir = Path(args.out) / run_name(args)
    if (run_dir / "training.json").exists():
        raise ConfigError(f"{run_dir} already exists; choose another --out/--run-name")
    run_dir.mkdir(parents=True, exist_ok=True)

    params = cfg.load_hyperparams("ppo", args.env, None, list(args.hyperparams))
    env_kwargs = params.get("env_kwargs") or {}
    venv = envs_mod.make_vec_env(args.env, args.n_envs, args.seed, envs_mod.TRAIN_SEED_SET, env_kwargs, "dummy")
    expert = MCAPolicy.from_env(venv.envs[0])
    model = make_learner(venv, params, args.seed)
    layouts = envs_mod.validation_layouts(args.n_eval_episodes) if args.n_eval_episodes > 0 else []

    started = time.time()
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
        "expert": EXPERT,
        "loss": args.loss,
        "observation_format": "flat",
        "train_seed_set": envs_mod.TRAIN_SEED_SET,
        "eval_seed_set": envs_mod.EVAL_SEED_SET,
        "eval_layouts": layouts,
        "hyperparameters": params,
        "args": dataclasses.asdict(args),
        "package_versions": package_versions(),
        "git_commit": git_commit(),
        "status": "running",
    }
    data = Dataset.empty(venv.observation_space.shape[0], venv.action_space.shape[0])
    totals = {"env_steps": 0, "expert_queries": 0, "eval_env_steps": 0}
    history: list[dict[str, Any]] = []
    n_rounds = 1 + (args.rounds if args.method == "dagger" else 0)
    for k in range(n_rounds):
        if k == 0:
            got = collect(venv, expert, None, args.demos, max_steps=args.max_steps, rng=rng)
            beta = 1.0
        else:
            beta = args.beta if k == 1 else 0.0
            got = collect(venv, expert, lambda o: learner_actions(model, o), args.round_episodes, beta, args.max_steps, rng)
        data.extend(got.data)
        totals["env_steps"] += got.env_steps
        totals["expert_queries"] += got.expert_queries
        set_obs_statistics(model.get_vec_normalize_env(), data.obs)
        before = dataset_loss(model, data, args.loss)
        after = fit(model, data, args.epochs, args.batch_size, args.learning_rate, args.loss, rng)
        row: dict[str, Any] = {
            "round": k,
            "beta": beta,
            "episodes": got.episodes,
            "env_steps": got.env_steps,
            "expert_queries": got.expert_queries,
            "expert_actions_executed": got.expert_executed,
            "dataset_size": len(data),
            "loss_before": before,
            "loss_after": after,
            "cumulative_env_steps": totals["env_steps"],
            "wall_time_s": round(time.time() - started, 2),
        }
        if layouts:
            row["validation"] = validate(lambda o: learner_actions(model, o), args.env, layouts, env_kwargs)
            totals["eval_env_steps"] += row["validation"]["env_steps"]
        history.append(row)
        save_model_and_stats(model, run_dir)
        record.update(totals, rounds=k, round_history=history, dataset_size=len(data), wall_time_s=round(time.time() - started, 2))
        write_json(run_dir / "training.json", record)
        if args.verbose:
            val = row.get("validation", {})
            print(
                f"round {k}: {got.episodes} episodes, {got.env_steps} steps, dataset {len(data)}, loss {before:.3f} -> {after:.3f}"
                + (f", validation success {val['success_rate']:.2f} collisions {val['collision_rate']:.2f}" if val else "")
            )
    venv.close()
    record["status"] = "finished"
    write_json(run_dir / "training.json", record)
    return run_dir


# ---------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    """One ``--kebab-case`` flag per field of :class:`ImitationArgs` (help from its docstrings)."""
    parser = argparse.ArgumentParser(
        prog="python -m baselines.rl.imitation",
        description="Behaviour cloning and DAgger of the analytic MCA on an SB3 PPO policy.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    helps = cfg.field_help(ImitationArgs)
    types = {"int": int, "float": float, "str": str, "int | None": int, "str | None": str}
    for f in dataclasses.fields(ImitationArgs):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        kwargs: dict[str, Any] = {"dest": f.name, "default": default, "help": helps.get(f.name, "")}
        if f.name == "hyperparams":
            kwargs.update(nargs="*", metavar="KEY=VALUE")
        else:
            kwargs["type"] = types[str(f.type)]
        if f.name in ("method", "loss"):
            kwargs["choices"] = list(METHODS if f.name == "method" else LOSSES)
        parser.add_argument("--" + f.name.replace("_", "-"), **kwargs)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = ImitationArgs(**vars(parser.parse_args(argv)))
    try:
        run_dir = train(args)
    except ConfigError as exc:
        parser.error(str(exc))
    print(f"{run_dir}: evaluate with mca-leaderboard evaluate --env {args.env} --policy sb3:ppo:{run_dir / 'model.zip'} --suite validation")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
