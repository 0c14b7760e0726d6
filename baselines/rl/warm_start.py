"""Warm start of an RL run from a saved policy (``dagger-ppo``: PPO fine-tuning of the DAgger learner).

    python -m baselines.rl.train --env MCAWaypoint-v0 --algo ppo --seed 1 \\
        --init-from baselines/rl/checkpoints/MCAWaypoint-v0__dagger__s1 --init-log-std -3.0 \\
        --hyperparams 'policy_kwargs.net_arch.pi=[512,512]' learning_rate=3e-5 --timesteps 300000

:func:`warm_start` copies into a fresh model (same algorithm, same network shapes) the policy
weights of ``FOLDER/model.zip`` and the observation statistics of ``FOLDER/vecnormalize.pkl``
(the network was trained on inputs normalized with them; the training VecNormalize then goes
on updating them, from a count as large as the imitation dataset, so they barely move), and
sets the Gaussian's ``log_std`` to ``init_log_std`` (the imitation fitted it to the small
residual of the expert's labels; PPO's exploration starts from this std instead). The value
head keeps what the source has (untrained for an imitation learner): PPO fits it from the
first rollout. The source may also be an RL learner (``hyperparams/ppo_navigation_ft.yml``
fine-tunes the shipped ``ppo-navigation`` seeds); one trained with ``norm_obs: false`` has no
observation statistics, and none are copied.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from baselines.rl.config import ConfigError


def check_init(folder: str | Path, init_log_std: float | None) -> Path:
    """The folder holding ``model.zip`` and ``vecnormalize.pkl``; ConfigError naming ``--init-from``/``--init-log-std``."""
    path = Path(folder)
    for name in ("model.zip", "vecnormalize.pkl"):
        if not (path / name).is_file():
            raise ConfigError(f"--init-from {folder}: no {name} in that folder")
    if init_log_std is not None and not (math.isfinite(init_log_std) and -10.0 <= init_log_std <= 2.0):
        raise ConfigError(f"--init-log-std must be a finite number in [-10, 2], got {init_log_std}")
    return path


def warm_start(model: Any, folder: str | Path, init_log_std: float | None = None) -> dict[str, Any]:
    """Load the source policy's weights and observation statistics into ``model``; returns what was done.

    Raises:
        ConfigError: the source's network does not have the model's shapes.
    """
    import torch
    from stable_baselines3.common.save_util import load_from_zip_file

    path = check_init(folder, init_log_std)
    _, params, _ = load_from_zip_file(path / "model.zip", device="cpu")
    source = params["policy"]
    target = model.policy.state_dict()
    wrong = sorted(k for k in target if k not in source or source[k].shape != target[k].shape)
    if wrong:
        raise ConfigError(f"--init-from {folder}: its network does not match the run's ({', '.join(wrong[:4])}...); use the same policy_kwargs")
    model.policy.load_state_dict(source, strict=True)
    if init_log_std is not None:
        with torch.no_grad():
            model.policy.log_std.fill_(float(init_log_std))
    vn = model.get_vec_normalize_env()
    if vn is not None and not vn.norm_obs:
        vn = None  # only the observation statistics travel; without norm_obs there are none
    if vn is not None:
        import pickle

        with open(path / "vecnormalize.pkl", "rb") as f:
            saved = pickle.load(f)
        vn.obs_rms = saved.obs_rms.copy()
    out = {"init_from": str(folder), "init_log_std": init_log_std, "obs_rms_count": None if vn is None else float(vn.obs_rms.count)}
    out.update(source_cost(path))
    return out


def source_cost(folder: Path) -> dict[str, Any]:
    """What the source run cost, from its ``training.json``: its method, expert, expert queries, env steps, wall time.

    Empty when the folder has no record, or one that counts no steps. A fine-tuned imitation learner then reports
    ``<method>-<algo>`` (``dagger-ppo``) with the source's expert queries, and its env steps counted
    from the source's. An RL source (no expert) counts the whole run that produced it: its
    ``timesteps`` and wall time, though the shipped checkpoint may be an earlier one (it was
    selected after the run had cost all of them).
    """
    import json

    record_path = folder / "training.json"
    if not record_path.is_file():
        return {}
    record = json.loads(record_path.read_text(encoding="utf-8"))
    steps = record.get("env_steps") or record.get("timesteps") or record.get("total_timesteps")
    if steps is None:
        return {}
    return {
        "source_method": record.get("method", record.get("algorithm")),
        "expert": record.get("expert"),
        "expert_queries": int(record.get("expert_queries") or 0),
        "source_env_steps": int(steps),
        "source_wall_time_s": record.get("wall_time_s"),
    }
