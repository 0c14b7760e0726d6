"""Episode recording: what one vehicle did during one episode, for the offline metrics.

An :class:`EpisodeTrace` holds an episode of N steps as plain numpy arrays, in two layouts:

* **state rows**, shape ``(N + 1,)`` (or ``(N + 1, k)``): row 0 is the state returned by
  ``reset()``; row k (k >= 1) is the state after the k-th ``step()``. Fields: ``time``, ``x``,
  ``y``, ``theta``, ``speed``, ``steering``, ``target``, ``clearance``, ``waypoint_index``.
* **step rows**, shape ``(N,)`` (or ``(N, k)``): row k - 1 belongs to the k-th ``step()``; the
  action of row k - 1 takes state row k - 1 to state row k. Fields: ``action``, ``reward``,
  ``cost``, ``collision`` and, for formations, ``formation_error`` (the value reported after
  the step; the reset placement is not scored).

Waypoint switches are listed separately: ``switch_errors[j] = (d, e_theta)`` (m, rad) as the
environment reported them in ``info["switch_error"]`` and ``switch_steps[j]`` is the state
row (1..N) of that step.

:class:`RecordEpisode` fills a trace from a running environment; :func:`trace_from_steps`
builds one from a reset info and per-step infos (tests, formation code, logs).
:meth:`EpisodeTrace.to_dict` / :meth:`EpisodeTrace.from_dict` give a strict-JSON form in which
non-finite floats are written as the strings ``"NaN"``, ``"Infinity"`` and ``"-Infinity"``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

#: Version of the dictionary layout written by :meth:`EpisodeTrace.to_dict`.
TRACE_FORMAT_VERSION = 1

_STATE_FIELDS = ("time", "x", "y", "theta", "speed", "steering", "clearance")
_STEP_FIELDS = ("reward", "cost")


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class EpisodeTrace:
    """One vehicle's episode; see the module docstring for the row layout.

    The arrays are converted to numpy and made read-only on construction, so a trace can be
    shared between metric functions without copies. Traces compare by identity.
    """

    time: np.ndarray
    """(N+1,) time since reset, s."""
    x: np.ndarray
    """(N+1,) position x of O_m, m."""
    y: np.ndarray
    """(N+1,) position y of O_m, m."""
    theta: np.ndarray
    """(N+1,) heading, rad (as reported, not unwrapped)."""
    speed: np.ndarray
    """(N+1,) speed v, m/s."""
    steering: np.ndarray
    """(N+1,) steering angle gamma, rad."""
    target: np.ndarray
    """(N+1, 4) current waypoint (x_T m, y_T m, theta_T rad, v_T m/s)."""
    clearance: np.ndarray
    """(N+1,) distance from the bounding circle to the nearest boundary, m (<= 0: contact)."""
    waypoint_index: np.ndarray
    """(N+1,) index of the current waypoint (int)."""
    action: np.ndarray
    """(N, 2) action passed to ``step()``, as given (the env clips it to [-1, 1])."""
    reward: np.ndarray
    """(N,) reward of each step."""
    cost: np.ndarray
    """(N,) safety cost of each step."""
    collision: np.ndarray
    """(N,) collision flag of each step (bool)."""
    switch_errors: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(M, 2) (d m, e_theta rad) at each waypoint switch."""
    switch_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """(M,) state row (1..N) at which each switch happened."""
    success: bool = False
    """``info["is_success"]`` of the last step."""
    terminated: bool = False
    truncated: bool = False
    formation_error: np.ndarray | None = None
    """(N,) distance to the formation's virtual target after each step, m; None if absent."""
    reward_terms: dict[str, float] = field(default_factory=dict)
    """Sum over the episode of each ``info["reward_terms"]`` entry."""

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in _STATE_FIELDS + _STEP_FIELDS:
            set_(self, name, np.array(getattr(self, name), dtype=np.float64).reshape(-1))
        set_(self, "waypoint_index", np.array(self.waypoint_index, dtype=np.int64).reshape(-1))
        set_(self, "collision", np.array(self.collision, dtype=bool).reshape(-1))
        set_(self, "target", np.array(self.target, dtype=np.float64).reshape(-1, 4))
        set_(self, "action", np.array(self.action, dtype=np.float64).reshape(-1, 2))
        set_(self, "switch_errors", np.array(self.switch_errors, dtype=np.float64).reshape(-1, 2))
        set_(self, "switch_steps", np.array(self.switch_steps, dtype=np.int64).reshape(-1))
        if self.formation_error is not None:
            set_(self, "formation_error", np.array(self.formation_error, dtype=np.float64).reshape(-1))
        set_(self, "success", bool(self.success))
        set_(self, "terminated", bool(self.terminated))
        set_(self, "truncated", bool(self.truncated))
        set_(self, "reward_terms", {str(k): float(v) for k, v in dict(self.reward_terms).items()})

        n_rows = self.time.shape[0]
        if n_rows < 1:
            raise ValueError("EpisodeTrace needs at least the reset row (time has length 0)")
        for name in _STATE_FIELDS + ("waypoint_index", "target"):
            if getattr(self, name).shape[0] != n_rows:
                raise ValueError(f"EpisodeTrace.{name} has {getattr(self, name).shape[0]} rows, expected {n_rows} (N+1)")
        step_fields = _STEP_FIELDS + ("action", "collision")
        if self.formation_error is not None:
            step_fields += ("formation_error",)
        for name in step_fields:
            if getattr(self, name).shape[0] != n_rows - 1:
                raise ValueError(f"EpisodeTrace.{name} has {getattr(self, name).shape[0]} rows, expected {n_rows - 1} (N)")
        if self.switch_steps.shape[0] != self.switch_errors.shape[0]:
            raise ValueError("EpisodeTrace.switch_steps and switch_errors differ in length")
        for name in _STATE_FIELDS + _STEP_FIELDS + (
            "waypoint_index", "collision", "target", "action", "switch_errors", "switch_steps"
        ):
            _frozen(getattr(self, name))
        if self.formation_error is not None:
            _frozen(self.formation_error)

    @property
    def num_steps(self) -> int:
        """N, the number of ``step()`` calls."""
        return int(self.time.shape[0] - 1)

    @property
    def reward_sum(self) -> float:
        """Undiscounted return, the sum of the step rewards."""
        return float(np.sum(self.reward))

    @property
    def pose(self) -> np.ndarray:
        """(N+1, 3) array of (x, y, theta)."""
        return np.column_stack([self.x, self.y, self.theta])

    def to_dict(self) -> dict[str, Any]:
        """Strict-JSON-safe dictionary (lists, bools, numbers and the non-finite strings)."""
        out: dict[str, Any] = {"format_version": TRACE_FORMAT_VERSION}
        for name in _STATE_FIELDS + _STEP_FIELDS + ("target", "action", "switch_errors"):
            out[name] = _encode(getattr(self, name))
        out["waypoint_index"] = [int(v) for v in self.waypoint_index]
        out["switch_steps"] = [int(v) for v in self.switch_steps]
        out["collision"] = [bool(v) for v in self.collision]
        out["success"] = self.success
        out["terminated"] = self.terminated
        out["truncated"] = self.truncated
        out["formation_error"] = None if self.formation_error is None else _encode(self.formation_error)
        out["reward_terms"] = {k: _encode_float(v) for k, v in self.reward_terms.items()}
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> EpisodeTrace:
        """Inverse of :meth:`to_dict` (also accepts ``None`` for NaN)."""
        version = data.get("format_version", TRACE_FORMAT_VERSION)
        if version != TRACE_FORMAT_VERSION:
            raise ValueError(f"unsupported EpisodeTrace format_version {version!r}")
        kwargs: dict[str, Any] = {}
        for name in _STATE_FIELDS + _STEP_FIELDS:
            kwargs[name] = _decode(data[name])
        kwargs["target"] = _decode(data["target"]).reshape(-1, 4)
        kwargs["action"] = _decode(data["action"]).reshape(-1, 2)
        kwargs["switch_errors"] = _decode(data.get("switch_errors", [])).reshape(-1, 2)
        kwargs["switch_steps"] = np.asarray(data.get("switch_steps", []), dtype=np.int64)
        kwargs["waypoint_index"] = np.asarray(data["waypoint_index"], dtype=np.int64)
        kwargs["collision"] = np.asarray(data["collision"], dtype=bool)
        for name in ("success", "terminated", "truncated"):
            kwargs[name] = bool(data.get(name, False))
        fe = data.get("formation_error")
        kwargs["formation_error"] = None if fe is None else _decode(fe)
        kwargs["reward_terms"] = {k: _decode_float(v) for k, v in dict(data.get("reward_terms", {})).items()}
        return cls(**kwargs)


def _encode_float(value: float) -> float | str:
    value = float(value)
    if math.isfinite(value):
        return value
    if math.isnan(value):
        return "NaN"
    return "Infinity" if value > 0 else "-Infinity"


def _decode_float(value: Any) -> float:
    return math.nan if value is None else float(value)  # float() parses "NaN"/"Infinity"


def _encode(array: np.ndarray) -> list:
    if array.ndim == 1:
        return [_encode_float(v) for v in array]
    return [_encode(row) for row in array]


def _decode(values: Any) -> np.ndarray:
    def walk(v: Any) -> Any:
        if isinstance(v, (list, tuple)):
            return [walk(e) for e in v]
        return _decode_float(v)

    return np.asarray(walk(values), dtype=np.float64)


def _require(info: Mapping[str, Any], key: str, where: str) -> Any:
    try:
        return info[key]
    except KeyError:
        raise KeyError(f"{where} info lacks the key {key!r} needed by the recorder") from None


def _state_row(info: Mapping[str, Any], where: str) -> tuple[float, ...]:
    pose = np.asarray(_require(info, "pose", where), dtype=np.float64).reshape(3)
    target = np.asarray(_require(info, "target", where), dtype=np.float64).reshape(4)
    return (
        float(_require(info, "time", where)),
        float(pose[0]),
        float(pose[1]),
        float(pose[2]),
        float(_require(info, "speed", where)),
        float(_require(info, "steering", where)),
        float(_require(info, "clearance", where)),
        *(float(v) for v in target),
    )


def trace_from_steps(
    reset_info: Mapping[str, Any],
    actions: Sequence[Any],
    infos: Sequence[Mapping[str, Any]],
    rewards: Sequence[SupportsFloat] | None = None,
    *,
    terminated: bool = False,
    truncated: bool = False,
    success: bool | None = None,
) -> EpisodeTrace:
    """Build an :class:`EpisodeTrace` from a reset info and the per-step actions and infos.

    Args:
        reset_info: info returned by ``reset()``; needs ``time``, ``pose``, ``speed``,
            ``steering``, ``target``, ``clearance`` (``waypoint_index`` defaults to 0).
        actions: the N actions passed to ``step()``, each of 2 elements.
        infos: the N infos returned by ``step()``; each needs the state keys above plus
            ``waypoint_index``, ``cost`` and ``collision``; ``switch_error``,
            ``formation_error``, ``reward_terms`` and ``is_success`` are read when present.
            ``formation_error`` must be in every step info or in none.
        rewards: the N rewards (zeros when None).
        terminated, truncated: the flags of the last step.
        success: overrides ``infos[-1]["is_success"]`` (False for an empty episode).
    """
    if len(actions) != len(infos):
        raise ValueError(f"got {len(actions)} actions but {len(infos)} infos")
    if rewards is not None and len(rewards) != len(infos):
        raise ValueError(f"got {len(rewards)} rewards but {len(infos)} infos")
    rows = [_state_row(reset_info, "reset")]
    wp = [int(reset_info.get("waypoint_index", 0))]
    cost, collision, formation, switch_err, switch_steps = [], [], [], [], []
    terms: dict[str, float] = {}
    for k, info in enumerate(infos, start=1):
        where = f"step {k}"
        rows.append(_state_row(info, where))
        wp.append(int(_require(info, "waypoint_index", where)))
        cost.append(float(_require(info, "cost", where)))
        collision.append(bool(_require(info, "collision", where)))
        if "formation_error" in info:
            formation.append(float(info["formation_error"]))
        if info.get("switch_error") is not None:
            d, e = np.asarray(info["switch_error"], dtype=np.float64).reshape(2)
            switch_err.append((float(d), float(e)))
            switch_steps.append(k)
        for name, value in dict(info.get("reward_terms", {}) or {}).items():
            terms[name] = terms.get(name, 0.0) + float(value)
    if formation and len(formation) != len(infos):
        raise ValueError("formation_error is present in some step infos but not in all")
    table = np.asarray(rows, dtype=np.float64)
    if success is None:
        success = bool(infos[-1].get("is_success", False)) if infos else False
    return EpisodeTrace(
        time=table[:, 0],
        x=table[:, 1],
        y=table[:, 2],
        theta=table[:, 3],
        speed=table[:, 4],
        steering=table[:, 5],
        clearance=table[:, 6],
        target=table[:, 7:11],
        waypoint_index=np.asarray(wp, dtype=np.int64),
        action=np.asarray([np.asarray(a, dtype=np.float64).reshape(2) for a in actions]).reshape(-1, 2),
        reward=np.zeros(len(infos)) if rewards is None else np.asarray([float(r) for r in rewards]),
        cost=np.asarray(cost),
        collision=np.asarray(collision, dtype=bool),
        switch_errors=np.asarray(switch_err).reshape(-1, 2),
        switch_steps=np.asarray(switch_steps, dtype=np.int64),
        success=success,
        terminated=terminated,
        truncated=truncated,
        formation_error=np.asarray(formation) if formation else None,
        reward_terms=terms,
    )


_KEPT_KEYS = (
    "time", "pose", "speed", "steering", "waypoint_index", "target", "clearance",
    "collision", "is_success", "cost", "reward_terms", "switch_error", "formation_error",
)


def _keep(info: Mapping[str, Any]) -> dict[str, Any]:
    """Copy the recorded keys of an info, so later in-place changes by the env do not leak in."""
    out: dict[str, Any] = {}
    for key in _KEPT_KEYS:
        if key in info:
            value = info[key]
            if isinstance(value, np.ndarray):
                value = value.copy()
            elif isinstance(value, Mapping):
                value = dict(value)
            out[key] = value
    return out


class RecordEpisode(gym.Wrapper):
    """Record every episode of a single-vehicle env into an :class:`EpisodeTrace`.

    After a step that returns ``terminated`` or ``truncated``, :attr:`last_trace` (alias
    :attr:`trace`) holds that episode. An episode cut short by ``reset()`` is dropped.
    Put the wrapper directly around the env so that the recorded actions are the ones the
    env receives (a rescaling wrapper inside it would change them).

    Args:
        env: the environment; its infos must carry the keys listed in :func:`trace_from_steps`.
        keep_traces: also append every finished trace to :attr:`traces`.
    """

    def __init__(self, env: gym.Env, keep_traces: bool = False) -> None:
        super().__init__(env)
        self.keep_traces = keep_traces
        self.traces: list[EpisodeTrace] = []
        self.last_trace: EpisodeTrace | None = None
        self._reset_info: dict[str, Any] | None = None
        self._actions: list[np.ndarray] = []
        self._infos: list[dict[str, Any]] = []
        self._rewards: list[float] = []

    @property
    def trace(self) -> EpisodeTrace | None:
        """The last finished episode (None before the first one ends)."""
        return self.last_trace

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._reset_info = _keep(info)
        self._actions, self._infos, self._rewards = [], [], []
        return obs, info

    def step(self, action):
        if self._reset_info is None:
            raise RuntimeError("RecordEpisode.step() called before reset()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._actions.append(np.array(action, dtype=np.float64).reshape(2))
        self._infos.append(_keep(info))
        self._rewards.append(float(reward))
        if terminated or truncated:
            self.last_trace = self.partial_trace(terminated=bool(terminated), truncated=bool(truncated))
            if self.keep_traces:
                self.traces.append(self.last_trace)
            self._reset_info = None
        return obs, reward, terminated, truncated, info

    def partial_trace(self, *, terminated: bool = False, truncated: bool = False) -> EpisodeTrace:
        """Trace of the running episode so far (flags as given; raises if none is running)."""
        if self._reset_info is None:
            raise RuntimeError("no episode is being recorded (call reset() first)")
        return trace_from_steps(
            self._reset_info, self._actions, self._infos, self._rewards,
            terminated=terminated, truncated=truncated,
        )
