"""Configuration of the single-vehicle task: sensors and reward weights, one dataclass each.

Dicts given to the environment are turned into these dataclasses with :func:`from_mapping`,
which rejects unknown keys by name.
"""

from __future__ import annotations

import dataclasses
import numbers
from dataclasses import dataclass
from typing import Any, Mapping, TypeVar

from mca_gym.validation import check_integer, check_keys, check_number

T = TypeVar("T")

MAX_RAYS = 3600
"""Most lidar rays (one every 0.1 degree)."""
MAX_MAP_OBSTACLES = 100
"""Most obstacle ellipses K the map sensor may report."""
MAX_SENSOR_RANGE = 100.0
"""Longest lidar range, in m."""


@dataclass(frozen=True)
class SensorConfig:
    """Sizes of the sensor block."""

    n_rays: int = 36
    """Lidar rays spread over 360 degrees."""
    max_range: float = 10.0
    """Lidar range, in m (the paper's LIDAR: 10 m)."""
    n_obstacles: int = 5
    """K, how many nearest obstacle ellipses the map sensor reports."""
    map: bool = True
    """Whether the map sensor is on; False: the obstacle rows and their mask are all zero (the
    lidar alone senses the obstacles)."""

    def __post_init__(self) -> None:
        if not isinstance(self.map, bool):
            raise ValueError(f"SensorConfig.map must be True or False, got {self.map!r}")
        check_integer(self.n_rays, "SensorConfig.n_rays", 1, MAX_RAYS)
        check_integer(self.n_obstacles, "SensorConfig.n_obstacles", 1, MAX_MAP_OBSTACLES)
        check_number(self.max_range, "SensorConfig.max_range", 0.0, MAX_SENSOR_RANGE, low_open=True)


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the named reward terms; the reward is sum(weight * term).

    The terms (``info["reward_terms"]``, unweighted) are: ``progress``, the decrease of the
    distance to the waypoint that was current at the start of the step (m); ``waypoint``, 1 when
    a waypoint is passed; ``success``, 1 when the final waypoint is reached; ``collision``, 1 on
    contact; ``steering_rate`` and ``acceleration``, the squared changes of the actual steering
    angle and speed over the step as fractions of what the actuators allow (in [0, 1]);
    ``time``, 1 every step.
    """

    progress: float = 1.0
    waypoint: float = 2.0
    success: float = 10.0
    collision: float = -20.0
    steering_rate: float = -0.2
    acceleration: float = -0.05
    time: float = -0.01

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check_number(getattr(self, f.name), f"RewardWeights.{f.name}")


def waypoint_reward_terms(
    d_before: float,
    d_after: float,
    passed: bool,
    success: bool,
    collision: bool,
    dv: float,
    dgamma: float,
    params: Any,
    control_period: float,
) -> dict[str, float]:
    """The unweighted MCAWaypoint reward terms of one step (see :class:`RewardWeights`).

    ``dv`` and ``dgamma`` are the changes of the actual speed (m/s) and steering angle (rad)
    over the step; ``params`` is the vehicle's :class:`~mca_gym.simulator.vehicle.VehicleParams`.
    """
    v_frac = dv / (params.accel_max * control_period)
    g_frac = dgamma / (params.steer_rate_max * control_period)
    return {
        "progress": d_before - d_after,
        "waypoint": 1.0 if passed and not success else 0.0,
        "success": 1.0 if success else 0.0,
        "collision": 1.0 if collision else 0.0,
        "steering_rate": g_frac * g_frac,
        "acceleration": v_frac * v_frac,
        "time": 1.0,
    }


def from_mapping(cls: type[T], value: T | Mapping[str, Any] | None, what: str) -> T:
    """``cls(**value)`` for a dict, ``cls()`` for None, or the instance itself.

    Unknown or non-string keys, and a value that is not a finite number for a numeric field,
    raise ValueError naming ``what.key``; ``cls`` itself checks the ranges.
    """
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if not isinstance(value, Mapping):
        raise ValueError(f"{what} must be a dict or a {cls.__name__}, got {type(value).__name__}")
    defaults = {f.name: f.default for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    check_keys(value, what, defaults)
    for name, given in value.items():
        default = defaults[name]
        if isinstance(default, numbers.Real) and not isinstance(default, bool):
            check_number(given, f"{what}.{name}")  # a str or None would raise TypeError inside cls
    return cls(**value)


@dataclasses.dataclass(frozen=True)
class WaypointEnvSettings:
    """The checked constructor settings shared by every MCAWaypoint front end (the pymunk env and
    the native vector env), so that both accept and refuse the same arguments alike."""

    difficulty: str
    seed_set: str
    vehicle_params: Any
    """:class:`~mca_gym.simulator.vehicle.VehicleParams`."""
    sensor_config: SensorConfig
    reward_weights: RewardWeights
    safety_margin: float
    """m."""
    n_substeps: int
    final_leg_starts: float = 0.0
    """Probability that a reset starts on the layout's final leg (:mod:`mca_gym.scenarios.curriculum`)."""
    e_dis: float | None = None
    """E_dis of Algorithm 1 for every layout, in m (None: each layout's own, 0.5 for the generated ones)."""

    def apply(self, env: Any) -> None:
        """Set each setting as an attribute of the env of the same name."""
        for f in dataclasses.fields(self):
            setattr(env, f.name, getattr(self, f.name))


def waypoint_env_settings(
    difficulty: str,
    seed_set: str,
    vehicle: Any,
    sensors: Any,
    reward_weights: Any,
    safety_margin: Any,
    n_substeps: Any,
    final_leg_starts: Any = 0.0,
    e_dis: Any = None,
) -> WaypointEnvSettings:
    """Check the MCAWaypoint constructor arguments; ValueError naming the field otherwise."""
    from mca_gym.scenarios.curriculum import check_final_leg_starts
    from mca_gym.scenarios.generator import DIFFICULTIES, SUITES  # here: the generator imports the vehicle, not config
    from mca_gym.validation import check_env_numbers
    from mca_gym.simulator.vehicle import VehicleParams

    if difficulty not in DIFFICULTIES:
        raise ValueError(f"unknown difficulty {difficulty!r}; known: {list(DIFFICULTIES)}")
    if seed_set not in SUITES:
        raise ValueError(f"unknown seed_set {seed_set!r}; known: {sorted(SUITES)}")
    margin, substeps = check_env_numbers(safety_margin, n_substeps)
    return WaypointEnvSettings(
        difficulty=difficulty,
        seed_set=seed_set,
        vehicle_params=from_mapping(VehicleParams, vehicle, "vehicle"),
        sensor_config=from_mapping(SensorConfig, sensors, "sensors"),
        reward_weights=from_mapping(RewardWeights, reward_weights, "reward_weights"),
        safety_margin=float(margin),
        n_substeps=int(substeps),
        final_leg_starts=check_final_leg_starts(final_leg_starts),
        e_dis=check_e_dis(e_dis),
    )


def check_e_dis(e_dis: Any) -> float | None:
    """The envs' ``e_dis`` setting: None (each layout's own) or a number of m in (0, 10]; ValueError naming it."""
    from mca_gym.scenarios.schema import E_DIS_RANGE
    from mca_gym.validation import check_number

    return None if e_dis is None else check_number(e_dis, "e_dis", *E_DIS_RANGE, low_open=True)
