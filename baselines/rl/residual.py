"""Residual RL on top of the analytic reference: an RL agent learns a bounded correction to the MCA.

The executed action is

    a = clip(a_mca(o) + bound * clip(a_learner(o), -1, 1), -1, 1)

(:func:`mca_gym.leaderboard.specs.residual_action`), with ``a_mca`` the normalized action of
the env's analytic reference (``MCAPolicy`` for MCAWaypoint, eq. 8-14 of the paper) on the same
observation o the learner reads, and ``bound`` the largest correction per action component as a
fraction of the normalized range [-1, 1]. The learner never sees privileged input: the reference
reads the observation too. With a learner output of 0 the policy is the reference, so training
starts at the reference's behaviour (SB3 initializes PPO's action head near 0) and the reward
decides where to move away from it.

Training: ``residual: {bound: B}`` in a YAML block of ``baselines.rl.train`` (or
``--hyperparams "residual={bound: 0.25}"``) wraps the training VecEnv and the validation env in
:class:`ResidualVecEnv` below VecNormalize; the run's ``model.zip`` is then the learner alone, and
the leaderboard loads the composition with the spec ``residual:ALGO:B:PATH.zip``.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from mca_gym.leaderboard.specs import MAX_RESIDUAL_BOUND, import_object, residual_action
from mca_gym.validation import check_keys, check_number


@dataclass(frozen=True)
class ResidualConfig:
    """The YAML's ``residual: {bound: B}``."""

    bound: float = 0.25
    """Largest correction per normalized action component, in (0, 2]."""

    def __post_init__(self) -> None:
        check_number(self.bound, "residual.bound", 0.0, MAX_RESIDUAL_BOUND, low_open=True)

    @classmethod
    def from_mapping(cls, value: Mapping[str, Any]) -> "ResidualConfig":
        """From ``{bound: B}``; a non-mapping or an unknown key raises ValueError naming ``residual``."""
        if not isinstance(value, Mapping):
            raise ValueError(f"residual must be a mapping {{bound: B}}, got {value!r}")
        check_keys(value, "residual", ("bound",))
        return cls(**dict(value))


def reference_path(env_id: str) -> str:
    """Import path of the leaderboard's analytic reference of ``env_id`` (what the ``mca`` spec names)."""
    from mca_gym.leaderboard.runners import runner_for

    return runner_for(env_id).reference


def reference_policy(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> Any:
    """The leaderboard's analytic reference of ``env_id`` (the ``mca`` spec), built for that env."""
    factory = import_object(reference_path(env_id))
    env = gym.make(env_id, **dict(env_kwargs or {}))
    try:
        return factory.from_env(env)
    finally:
        env.close()


class ResidualVecEnv(VecEnvWrapper):
    """Executes ``residual_action(reference(obs), action, bound)`` for the agent's ``action``.

    The reference reads the raw observations, so the wrapper must sit below VecNormalize. The
    observations, rewards and infos are the wrapped env's; ``infos[i]["residual_correction"]``
    is the applied change of the action, ``a - a_mca``, after clipping.
    """

    def __init__(self, venv: VecEnv, reference: Any, bound: float) -> None:
        super().__init__(venv)
        check_number(bound, "residual.bound", 0.0, MAX_RESIDUAL_BOUND, low_open=True)
        self.reference = reference
        self.bound = float(bound)
        self._obs: np.ndarray | None = None
        self._correction: np.ndarray | None = None

    def reset(self):
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise RuntimeError("ResidualVecEnv.step_async called before reset")
        base, _ = self.reference.predict(self._obs, deterministic=True)
        base = np.asarray(base, dtype=np.float32).reshape(self.num_envs, -1)
        executed = residual_action(base, np.asarray(actions).reshape(base.shape), self.bound)
        self._correction = executed - base
        self.venv.step_async(executed)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs  # after an autoreset: the next episode's first observation
        if self._correction is not None:
            for info, corr in zip(infos, self._correction):
                info["residual_correction"] = corr
        return obs, rewards, dones, infos


def wrap_residual(
    venv: VecEnv, eval_env: VecEnv | None, spec: Mapping[str, Any] | None, env_id: str, env_kwargs: Mapping[str, Any] | None
) -> tuple[VecEnv, VecEnv | None]:
    """(venv, eval_env) both wrapped in :class:`ResidualVecEnv` for the YAML's ``residual`` (None: unchanged)."""
    if spec is None:
        return venv, eval_env
    config = ResidualConfig.from_mapping(spec)
    reference = reference_policy(env_id, env_kwargs)
    venv = ResidualVecEnv(venv, reference, config.bound)
    if eval_env is not None:
        eval_env = ResidualVecEnv(eval_env, reference, config.bound)
    return venv, eval_env


def residual_spec(algo: str, bound: float, path: str) -> str:
    """The leaderboard spec of a residual checkpoint: ``residual:ALGO:BOUND:PATH``."""
    return f"residual:{algo}:{float(bound):g}:{path}"


# ------------------------------------------------------------------ statistics
def correction_stats(policy: Any, env_id: str, layouts: list[int], threshold: float = 0.01) -> dict[str, Any]:
    """How far a :class:`~mca_gym.leaderboard.specs.ResidualPolicy` moves the reference, on ``layouts``.

    Returns, per action component (speed, steering): the mean and 95th percentile of
    |a - a_mca| over every step, the share of steps where it exceeds ``threshold``, and the
    share of steps at the bound; plus the number of steps and successes.
    """
    from baselines.rl.envs import EVAL_SEED_SET, env_kwargs_for

    env = gym.make(env_id, **env_kwargs_for(env_id, EVAL_SEED_SET, None))
    changes, successes = [], 0
    try:
        for seed in layouts:
            obs, _ = env.reset(seed=seed)
            done, info = False, {}
            while not done:
                base, _ = policy.reference.predict(obs, deterministic=True)
                correction, _ = policy.learner.predict(obs, deterministic=True)
                action = residual_action(base, correction, policy.bound)  # what policy.predict returns, the reference run once
                changes.append(np.abs(action - base))
                obs, _, term, trunc, info = env.step(action)
                done = term or trunc
            successes += bool(info.get("is_success", False))
    finally:
        env.close()
    c = np.asarray(changes, dtype=np.float64).reshape(-1, 2)
    at_bound = c >= policy.bound - 1e-6
    return {
        "episodes": len(layouts),
        "successes": successes,
        "steps": int(len(c)),
        "bound": policy.bound,
        "mean_abs_correction": c.mean(0).round(4).tolist(),
        "p95_abs_correction": np.percentile(c, 95, axis=0).round(4).tolist(),
        "share_above_threshold": (c > threshold).mean(0).round(4).tolist(),
        "share_at_bound": at_bound.mean(0).round(4).tolist(),
    }


def main(argv: list[str] | None = None) -> int:
    """``python -m baselines.rl.residual --policy residual:ALGO:B:PATH``: correction statistics on validation layouts."""
    import argparse

    from baselines.rl.envs import validation_layouts
    from mca_gym.leaderboard.errors import LeaderboardError
    from mca_gym.leaderboard.specs import parse_spec, policy_source

    p = argparse.ArgumentParser(prog="python -m baselines.rl.residual", description=main.__doc__)
    p.add_argument("--policy", required=True, help="a residual:ALGO:BOUND:PATH.zip spec")
    p.add_argument("--env", default="MCAWaypoint-v0")
    p.add_argument("--episodes", type=int, default=20, help="the first N validation layouts")
    args = p.parse_args(argv)
    try:
        spec = parse_spec(args.policy, reference_path(args.env))
        if spec.kind != "residual":
            raise LeaderboardError(f"--policy must be a residual: spec, got {args.policy!r}")
        env = gym.make(args.env, observation_format="flat")
        policy = policy_source(spec).build(env)
        env.close()
    except LeaderboardError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(correction_stats(policy, args.env, validation_layouts(args.episodes)), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
