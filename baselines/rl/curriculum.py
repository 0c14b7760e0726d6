"""An accuracy curriculum for training: Algorithm 1's tolerance E_dis shrinks as training goes on.

The final target ends the task only inside E_dis = 0.5 m (sec. II-A). From scratch, PPO's
learners pass it 0.5-2.5 m off, and a learner trained at a fixed wider E_dis learns to pass
just inside that one (traced on validation: closest approaches of 0.5-1.2 m after training at
1 m). So the YAML's ``e_dis_schedule: {start: S, end: E, until: U}`` sets the training env's
E_dis to S at step 0, lowers it linearly to E at the fraction U of the run's total steps, and
keeps E after that; E below the task's 0.5 m asks for more precision than the test does. Only
the training env follows it (``set_e_dis`` of both MCAWaypoint front ends, applied from the
next reset); validation and the leaderboard play the layouts' own E_dis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

from stable_baselines3.common.callbacks import BaseCallback


@dataclass(frozen=True)
class EDisSchedule:
    """E_dis from ``start`` to ``end`` (m), linear in the run's progress until the fraction ``until``."""

    start: float
    end: float
    until: float = 1.0

    @classmethod
    def from_mapping(cls, spec: Any) -> "EDisSchedule":
        """The YAML's ``e_dis_schedule``; ValueError naming the key for anything else."""
        from mca_gym.scenarios.schema import E_DIS_RANGE
        from mca_gym.validation import check_number

        if not isinstance(spec, Mapping) or not {"start", "end"} <= set(spec) or set(spec) - {"start", "end", "until"}:
            raise ValueError(f"e_dis_schedule must be a mapping {{start: M, end: M[, until: FRACTION]}}, got {spec!r}")
        start = check_number(spec["start"], "e_dis_schedule.start", *E_DIS_RANGE, low_open=True)
        end = check_number(spec["end"], "e_dis_schedule.end", *E_DIS_RANGE, low_open=True)
        until = check_number(spec.get("until", 1.0), "e_dis_schedule.until", 0.0, 1.0, low_open=True)
        return cls(start, end, until)

    def value(self, progress: float) -> float:
        """E_dis (m) at ``progress`` = steps done / total steps."""
        t = min(max(progress / self.until, 0.0), 1.0)
        return self.start + (self.end - self.start) * t


class EDisScheduleCallback(BaseCallback):
    """Before every rollout, set the training env's E_dis from the schedule (``env_method("set_e_dis")``)."""

    def __init__(self, schedule: EDisSchedule, total_timesteps: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.schedule = schedule
        self.total_timesteps = int(total_timesteps)
        self.current: float = math.nan
        """The E_dis last set, in m."""

    def _on_rollout_start(self) -> None:
        self.current = self.schedule.value(self.model.num_timesteps / max(1, self.total_timesteps))
        self.training_env.env_method("set_e_dis", self.current)
        self.logger.record("curriculum/e_dis", self.current)

    def _on_step(self) -> bool:
        return True
