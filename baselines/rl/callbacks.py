"""Callbacks of the RL baselines: resumable checkpoints, validation evaluation, best-model saving.

A checkpoint is a folder ``RUN/checkpoints/step_<N>/`` holding ``model.zip``,
``vecnormalize.pkl`` (when observations are normalized), ``replay_buffer.pkl`` (SAC, TD3) and
``state.json``. It is written under a temporary name and renamed when complete; then
``RUN/checkpoints/latest.json`` (written atomically too) points at it. A run killed at any
moment therefore leaves the previous checkpoint usable.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

LATEST = "latest.json"
"""Name of the pointer to the last complete checkpoint, inside the checkpoints folder."""


def write_json(path: str | Path, data: Any) -> None:
    """Write JSON atomically (temporary file, then rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2, sort_keys=False, default=_json_default)
        f.write("\n")
    os.replace(tmp, path)


def _json_default(value: Any) -> Any:
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    return repr(value)


def latest_checkpoint(checkpoint_dir: str | Path) -> tuple[Path, dict[str, Any]] | None:
    """The last complete checkpoint folder and its state, or None when there is none."""
    checkpoint_dir = Path(checkpoint_dir)
    pointer = checkpoint_dir / LATEST
    if not pointer.is_file():
        return None
    with open(pointer, encoding="utf-8") as f:
        state = json.load(f)
    folder = checkpoint_dir / state["folder"]
    if not (folder / "model.zip").is_file():
        raise FileNotFoundError(f"{pointer} names {folder}, which has no model.zip")
    return folder, state


def save_model_and_stats(model, folder: str | Path) -> list[str]:
    """Save ``model.zip`` and, when the model has a VecNormalize env, ``vecnormalize.pkl`` into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / "model.zip")
    files = ["model.zip"]
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        vec_normalize.save(str(folder / "vecnormalize.pkl"))
        files.append("vecnormalize.pkl")
    return files


class ResumableCheckpoint(BaseCallback):
    """Every ``save_freq`` environment steps, save a checkpoint from which ``--resume`` continues.

    Checkpoints are taken at the start of a rollout, when the previous rollout has been
    trained on, so that the saved step count matches what the saved weights learned from.
    ``state_fn`` returns extra fields of ``state.json`` (wall time, evaluation state, ...);
    ``on_save`` is called after each checkpoint (e.g. to refresh training.json).
    """

    def __init__(
        self,
        checkpoint_dir: str | Path,
        save_freq: int,
        save_replay_buffer: bool = True,
        keep: int = 2,
        state_fn: Callable[[], dict[str, Any]] | None = None,
        on_save: Callable[[dict[str, Any]], None] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.checkpoint_dir = Path(checkpoint_dir)
        self.save_freq = int(save_freq)
        self.save_replay_buffer = save_replay_buffer
        self.keep = max(1, int(keep))
        self.state_fn = state_fn
        self.on_save = on_save
        self._last_saved: int | None = None

    def _init_callback(self) -> None:
        self.checkpoint_dir.mkdir(parents=True, exist_ok=True)
        self._last_saved = self.model.num_timesteps

    def _on_rollout_start(self) -> None:
        if self.save_freq > 0 and self.model.num_timesteps - (self._last_saved or 0) >= self.save_freq:
            self.save()

    def _on_step(self) -> bool:
        return True

    def save(self) -> dict[str, Any]:
        """Write a checkpoint now; returns its state."""
        self.checkpoint_dir.mkdir(parents=True, exist_ok=True)
        steps = int(self.model.num_timesteps)
        name = f"step_{steps:010d}"
        final = self.checkpoint_dir / name
        tmp = self.checkpoint_dir / (name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        files = save_model_and_stats(self.model, tmp)
        if self.save_replay_buffer and isinstance(self.model, OffPolicyAlgorithm) and self.model.replay_buffer is not None:
            self.model.save_replay_buffer(tmp / "replay_buffer.pkl")
            files.append("replay_buffer.pkl")
        state = {"num_timesteps": steps, "folder": name, "files": files, "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        if self.state_fn is not None:
            state.update(self.state_fn())
        write_json(tmp / "state.json", state)
        shutil.rmtree(final, ignore_errors=True)
        os.replace(tmp, final)
        write_json(self.checkpoint_dir / LATEST, state)
        self._last_saved = steps
        self._prune(keep_name=name)
        if self.verbose:
            print(f"checkpoint at {steps} steps -> {final}")
        if self.on_save is not None:
            self.on_save(state)
        return state

    def _prune(self, keep_name: str) -> None:
        folders = sorted(p for p in self.checkpoint_dir.glob("step_*") if p.is_dir() and not p.name.endswith(".tmp"))
        old = [p for p in folders if p.name != keep_name][: max(0, len(folders) - self.keep)]
        for p in old:
            shutil.rmtree(p, ignore_errors=True)
        # Only the newest checkpoint keeps its (large) replay buffer.
        for p in folders:
            if p.name != keep_name and (p / "replay_buffer.pkl").exists():
                (p / "replay_buffer.pkl").unlink()


class ValidationEvalCallback(EvalCallback):
    """EvalCallback that reseeds the evaluation env before every evaluation.

    With :class:`baselines.rl.envs.LayoutCycle` in the eval env, the reseed restarts the cycle,
    so every evaluation runs the same validation layouts (the first ``n_eval_episodes``), and
    evaluations at different times (and of different runs) are comparable.
    """

    def __init__(
        self, eval_env, eval_seed: int = 0, clock: Callable[[], float] | None = None, entries_per_episode: int = 1, **kwargs
    ) -> None:
        super().__init__(eval_env, **kwargs)
        self.eval_seed = int(eval_seed)
        self.last_success_rate: float | None = None
        self.clock = clock
        """The run's cumulative wall-clock time (s), for the history's ``wall_time_s``; None: no history
        (the history needs the infos' ``steering``, ``is_success`` and ``collision`` or ``episode_contact``)."""
        self.entries_per_episode = int(entries_per_episode)
        """Vector entries that share one episode: the followers of one formation (1 for MCAWaypoint).
        The history keeps one row per episode: its success, whether it ended on a contact, and the
        means over the entries of their RMS steering rate and (formation) RMS formation error."""
        self._parts: dict[int, list[tuple[bool, bool, float, float | None]]] = {}
        self._formation_error: dict[int, list[float]] = {}
        self.history: list[dict[str, Any]] = []
        """One row per evaluation, in the layout of ``baselines.rl.imitation``'s ``round_history``:
        ``cumulative_env_steps``, ``wall_time_s`` and ``validation`` (see :meth:`_episode_outcomes`)."""
        self._episodes: list[tuple[bool, bool, float, float | None]] = []
        self._steering: dict[int, list[float]] = {}

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        """SB3's success bookkeeping, plus each episode's collision and RMS steering rate."""
        super()._log_success_callback(locals_, globals_)
        if self.clock is None:
            return
        info, i = locals_["info"], int(locals_["i"])
        if "steering" in info:  # episodes start at rest, steering 0 (the reset's sample of the leaderboard's trace)
            self._steering.setdefault(i, [0.0]).append(float(info["steering"]))
        if "formation_error" in info:
            self._formation_error.setdefault(i, []).append(float(info["formation_error"]))
        if locals_["done"]:
            contact = info.get("episode_contact", info.get("collision"))  # the formation's, else the vehicle's
            errors = self._formation_error.pop(i, None)
            parts = self._parts.setdefault(i // self.entries_per_episode, [])
            parts.append((
                bool(info.get("is_success")), bool(contact), self._steering_rms(self._steering.pop(i, [])),
                None if not errors else float(np.sqrt(np.mean(np.square(errors)))),
            ))  # fmt: skip
            if len(parts) == self.entries_per_episode:
                success, contacts, rates, errors = zip(*self._parts.pop(i // self.entries_per_episode))
                error = None if None in errors else float(np.mean(errors))
                self._episodes.append((success[0], any(contacts), float(np.mean(rates)), error))

    def _steering_rms(self, steering: list[float]) -> float:
        """RMS steering rate (rad/s) of one episode's actual steering angles (the leaderboard's metric)."""
        from mca_gym.evaluation.metrics import rms, steering_rate

        if len(steering) < 2:
            return 0.0
        period = float(self.eval_env.get_attr("control_period")[0])
        return float(rms(steering_rate(np.array(steering), period)))

    def _on_step(self) -> bool:
        due = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if due:
            self.eval_env.seed(self.eval_seed)
            self._episodes, self._steering, self._parts, self._formation_error = [], {}, {}, {}
        keep_going = super()._on_step()
        if due and self._is_success_buffer:
            self.last_success_rate = float(np.mean(self._is_success_buffer))
        if due and self.clock is not None and self._episodes:
            self.history.append(
                {
                    "cumulative_env_steps": int(self.num_timesteps),
                    "wall_time_s": round(float(self.clock()), 2),
                    "validation": self._episode_outcomes(),
                }
            )
        return keep_going

    def _episode_outcomes(self) -> dict[str, Any]:
        """Rates and per-episode outcomes of the last evaluation, in layout order (as ``imitation.validate``)."""
        from baselines.rl.imitation import validation_summary

        success, collision, rates, errors = (list(col) for col in zip(*self._episodes))
        out = validation_summary(success, collision, rates, int(sum(self.evaluations_length[-1])) if self.evaluations_length else 0)
        if None not in errors:  # the formation followers (as baselines.rl.imitation_formation.validate)
            out.update(formation_error_rms_m=float(np.mean(errors)), episode_formation_error_rms_m=errors)
        return out

    def state(self) -> dict[str, Any]:
        """What a resumed run needs to go on: the best mean reward so far and the evaluation history."""
        best = self.best_mean_reward
        return {
            "best_mean_reward": None if not np.isfinite(best) else float(best),
            "last_mean_reward": _finite(self.last_mean_reward),
            "history": self.history,
        }

    def restore(self, state: dict[str, Any], log_path: str | Path | None = None) -> None:
        """Restore the best mean reward and the evaluation history (evaluations.npz) of a resumed run."""
        if state.get("best_mean_reward") is not None:
            self.best_mean_reward = float(state["best_mean_reward"])
        self.history = list(state.get("history") or [])
        if log_path is not None and Path(log_path).is_file():
            with np.load(log_path, allow_pickle=False) as data:
                self.evaluations_timesteps = [int(t) for t in data["timesteps"]]
                self.evaluations_results = [list(r) for r in data["results"]]
                self.evaluations_length = [list(r) for r in data["ep_lengths"]]
                if "successes" in data:
                    self.evaluations_successes = [list(r) for r in data["successes"]]


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


class SaveBestModel(BaseCallback):
    """``callback_on_new_best`` of the EvalCallback: save ``model.zip``, ``vecnormalize.pkl`` and ``best.json`` into ``folder``.

    The files have the same names as the final model's, so the leaderboard reads either folder alike.
    """

    def __init__(self, folder: str | Path, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.folder = Path(folder)

    def _on_step(self) -> bool:
        parent = self.parent
        save_model_and_stats(self.model, self.folder)
        success = float(np.mean(parent._is_success_buffer)) if parent is not None and parent._is_success_buffer else None
        write_json(
            self.folder / "best.json",
            {
                "num_timesteps": int(self.model.num_timesteps),
                "mean_reward": None if parent is None else float(parent.best_mean_reward),
                "success_rate": success,
                "selected_on": "validation",
            },
        )
        return True
