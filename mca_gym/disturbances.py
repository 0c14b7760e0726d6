"""Disturbances: sensing noise, actuation errors and model mismatch, one typed config for both envs.

What a disturbance changes, and where (every draw comes from the env's dedicated generator,
:func:`disturbance_rng`, so a seeded episode repeats bit for bit, and with every disturbance
off the env draws exactly what it draws without this module):

Sensing (what the policy observes; the world itself is untouched)
    ``lidar_noise_std`` (m) adds white Gaussian noise to every lidar range, then clips it to
    [0, max_range]; ``lidar_dropout`` (probability) makes a ray return max_range.
    ``map_noise_std`` (m) and ``map_angle_noise_std`` (rad) are errors on each map ellipse's
    centre and semi-axes, and on its angle Omega: drawn once per episode and per obstacle (a
    wrong map), or every step with ``map_noise_per_step``; the lidar sees the true ellipses.
    ``obstacle_velocity_noise_std`` (m/s) adds white noise to each reported obstacle velocity
    (static obstacles included: a tracker does not know which ones stand still), every step.
    ``pose_noise_std`` (m) and ``heading_noise_std`` (rad) are a localisation error, drawn
    every step: the ego pose used to express the waypoints, the obstacles (and, in formation,
    the virtual target and the other vehicles) in the ego frame is the true pose plus that error.
    The lidar, mounted on the vehicle, and the ego speed and steering are not affected.

Actuation (what reaches the wheels; applied to the commanded speed and steering angle)
    ``action_noise_std`` (normalized action units) adds white noise to the command, scaled as
    the action is (sigma (v_max - v_min) / 2 on the speed, sigma gamma_max on the steering),
    then clips it to the vehicle's ranges; ``actuator_delay_steps`` (int) applies each command k
    control periods late (the vehicle holds (0, 0) commands for the first k); then the speed
    command is multiplied by ``speed_gain`` and the steering command by ``steering_gain``, and
    ``steering_bias`` (rad) is added to it (a miscalibrated servo). The world's rate limits and
    saturation then apply as always; the ego observation reports the actual speed and steering.

Model mismatch (the true vehicle in the world)
    ``wheelbase_scale`` multiplies the true wheelbase l_b, so the true turning radius is
    ``wheelbase_scale l_b / tan(gamma)`` (eq. 7). ``wheelbase_scale_range``,
    ``steering_gain_range`` and ``speed_gain_range`` (lo, hi) draw that factor uniformly once per
    episode instead. The env's ``vehicle_params``, which ``from_env`` hands to every policy,
    stay the nominal ones.

Formation only (:class:`mca_gym.envs.formation.FormationParallelEnv`)
    ``leader_state_delay_steps`` (int): the followers' virtual targets are built from the
    leader's state of k control periods ago; ``leader_state_loss`` (probability per step): the
    leader's message of a step is lost and the followers keep building their targets from the
    last one received. The rewards, the info and the metrics measure the true targets.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections import deque
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from mca_gym.validation import check_integer, check_number

DISTURBANCE_STREAM = 0xD157
"""Second word of the seed of the disturbances' own generator (``[seed, DISTURBANCE_STREAM]``)."""

STD_BOUND = 10.0
"""Largest std of a length (m), a velocity (m/s) or an action (normalized units)."""
ANGLE_BOUND = math.pi
"""Largest std of an angle error, and largest |steering_bias|, in rad."""
FACTOR_BOUNDS = (0.1, 10.0)
"""Range of the model factors wheelbase_scale, steering_gain and speed_gain."""
MAX_DELAY_STEPS = 100
"""Longest actuator or leader-state delay, in control periods."""
MIN_SEMI_AXIS = 0.05
"""Smallest semi-axis a noisy map reports, in m."""

_FACTORS = ("wheelbase_scale", "steering_gain", "speed_gain")
_FORMATION_ONLY = ("leader_state_delay_steps", "leader_state_loss")


@dataclass(frozen=True)
class Disturbances:
    """Every disturbance, off by default (see the module docstring for what each one does)."""

    lidar_noise_std: float = 0.0
    """Std of the white noise on each lidar range, in m."""
    lidar_dropout: float = 0.0
    """Probability that a ray returns max_range, per ray and step."""
    map_noise_std: float = 0.0
    """Std of the error on each map ellipse's centre coordinates and semi-axes, in m."""
    map_angle_noise_std: float = 0.0
    """Std of the error on each map ellipse's angle Omega, in rad."""
    map_noise_per_step: bool = False
    """Draw the map error anew every step (False: once per episode)."""
    obstacle_velocity_noise_std: float = 0.0
    """Std of the white noise on each reported obstacle velocity component, in m/s."""
    pose_noise_std: float = 0.0
    """Std of the localisation error on each position coordinate, in m."""
    heading_noise_std: float = 0.0
    """Std of the localisation error on the heading, in rad."""
    action_noise_std: float = 0.0
    """Std of the white noise on the command, in normalized action units ([-1, 1] spans the range)."""
    actuator_delay_steps: int = 0
    """Control periods between a command and its application."""
    steering_bias: float = 0.0
    """Offset added to the steering command, in rad."""
    wheelbase_scale: float = 1.0
    """True wheelbase over the nominal one."""
    steering_gain: float = 1.0
    """Factor on the steering command."""
    speed_gain: float = 1.0
    """Factor on the speed command."""
    wheelbase_scale_range: tuple[float, float] | None = None
    """(lo, hi): wheelbase_scale drawn uniformly per episode (wheelbase_scale must stay 1)."""
    steering_gain_range: tuple[float, float] | None = None
    """(lo, hi): steering_gain drawn uniformly per episode (steering_gain must stay 1)."""
    speed_gain_range: tuple[float, float] | None = None
    """(lo, hi): speed_gain drawn uniformly per episode (speed_gain must stay 1)."""
    leader_state_delay_steps: int = 0
    """Formation: control periods by which the leader's state reaches the followers late."""
    leader_state_loss: float = 0.0
    """Formation: probability per step that the leader's state is lost."""

    def __post_init__(self) -> None:
        w = "disturbances."
        for name in ("lidar_noise_std", "map_noise_std", "obstacle_velocity_noise_std", "pose_noise_std",
                     "action_noise_std"):
            check_number(getattr(self, name), w + name, 0.0, STD_BOUND)
        for name in ("map_angle_noise_std", "heading_noise_std"):
            check_number(getattr(self, name), w + name, 0.0, ANGLE_BOUND)
        for name in ("lidar_dropout", "leader_state_loss"):
            check_number(getattr(self, name), w + name, 0.0, 1.0)
        check_number(self.steering_bias, w + "steering_bias", -ANGLE_BOUND, ANGLE_BOUND)
        for name in ("actuator_delay_steps", "leader_state_delay_steps"):
            check_integer(getattr(self, name), w + name, 0, MAX_DELAY_STEPS)
        if not isinstance(self.map_noise_per_step, (bool, np.bool_)):
            raise ValueError(f"{w}map_noise_per_step must be true or false, got {self.map_noise_per_step!r}")
        lo, hi = FACTOR_BOUNDS
        for name in _FACTORS:
            check_number(getattr(self, name), w + name, lo, hi)
            span = getattr(self, name + "_range")
            if span is None:
                continue
            if isinstance(span, (str, bytes)) or not hasattr(span, "__len__") or len(span) != 2:
                raise ValueError(f"{w}{name}_range must be a pair (lo, hi), got {span!r}")
            a = check_number(span[0], f"{w}{name}_range[0]", lo, hi)
            b = check_number(span[1], f"{w}{name}_range[1]", lo, hi)
            if a > b:
                raise ValueError(f"{w}{name}_range must have lo <= hi, got {span!r}")
            if getattr(self, name) != 1.0:
                raise ValueError(f"{w}{name} and {w}{name}_range exclude each other; give one")
            object.__setattr__(self, name + "_range", (a, b))

    # ---------------------------------------------------------------- groups
    @property
    def active(self) -> bool:
        """Whether any disturbance is on."""
        return self != Disturbances()

    @property
    def map_active(self) -> bool:
        """Whether the map sensor's ellipses or velocities are perturbed."""
        return bool(self.map_noise_std or self.map_angle_noise_std or self.obstacle_velocity_noise_std)

    @property
    def pose_active(self) -> bool:
        """Whether there is localisation noise."""
        return bool(self.pose_noise_std or self.heading_noise_std)

    @property
    def lidar_active(self) -> bool:
        """Whether the lidar is perturbed."""
        return bool(self.lidar_noise_std or self.lidar_dropout)

    @property
    def leader_link_active(self) -> bool:
        """Whether the leader's state reaches the followers late or not at all (formation)."""
        return bool(self.leader_state_delay_steps or self.leader_state_loss)

    def changed(self) -> dict[str, Any]:
        """The fields that differ from the defaults, JSON-safe (ranges as lists)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value != f.default:
                out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    def check_for(self, env: str) -> "Disturbances":
        """Self, or ValueError naming a formation-only key set on the waypoint env (``env="waypoint"``)."""
        if env == "waypoint":
            for name in _FORMATION_ONLY:
                if getattr(self, name):
                    raise ValueError(f"disturbances.{name} applies to the formation env only")
        return self


NOISY_WAYPOINT = Disturbances(
    lidar_noise_std=0.05,
    lidar_dropout=0.02,
    map_noise_std=0.1,
    map_angle_noise_std=0.05,
    pose_noise_std=0.05,
    heading_noise_std=0.02,
    action_noise_std=0.05,
    actuator_delay_steps=1,
    wheelbase_scale=1.1,
)
"""The default noisy level of ``MCAWaypointNoisy-v0`` (README, "Disturbances")."""
NOISY_FORMATION = dataclasses.replace(NOISY_WAYPOINT, leader_state_delay_steps=2, leader_state_loss=0.1)
"""The default noisy level of ``formation_noisy_v0``: the waypoint level plus a leader link
0.2 s late that loses 10% of its messages."""


def load_disturbances(spec: Any) -> Disturbances:
    """A :class:`Disturbances` from None (all off), an instance, a dict or a YAML file path.

    Unknown keys, values of the wrong type or out of range raise one ValueError naming
    ``disturbances.<key>``; an unreadable or malformed file raises ValueError naming the file.
    """
    if spec is None:
        return Disturbances()
    if isinstance(spec, Disturbances):
        return spec
    if isinstance(spec, (str, os.PathLike)):
        spec = _read_yaml(os.fspath(spec))
    if not isinstance(spec, Mapping):
        raise ValueError(f"disturbances must be a dict, a Disturbances or a YAML file path, got {type(spec).__name__}")
    from mca_gym.config import from_mapping

    return from_mapping(Disturbances, spec, "disturbances")


def _read_yaml(path: str) -> Any:
    try:
        import yaml
    except ImportError as exc:  # pragma: no cover - pyyaml comes with the rl extra
        raise ValueError(f"disturbances file {path}: reading YAML needs pyyaml (pip install pyyaml)") from exc
    try:
        with open(path, encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"disturbances file {path}: {type(exc).__name__}: {exc}") from None
    if not isinstance(data, Mapping):
        raise ValueError(f"disturbances file {path} must hold a mapping of keys to values, got {type(data).__name__}")
    return data


def disturbance_rng(seed: int | None) -> np.random.Generator:
    """The disturbances' own generator, seeded from the env's seed (fresh entropy for None)."""
    if seed is None or seed < 0:
        return np.random.default_rng()
    return np.random.default_rng([int(seed), DISTURBANCE_STREAM])


# -------------------------------------------------------------------- the map sensor's view
class ObstacleMap:
    """The obstacle ellipses as the map sensor reports them: the world's, plus the map errors.

    It has the attributes the map sensor reads of a :class:`mca_gym.simulator.world.World`
    (``n_obstacles``, ``obstacle_centers``, ``obstacle_axes``, ``obstacle_max_axis``,
    ``obstacle_angles``, ``obstacle_velocities``, ``obstacle_rows``), so it stands in for the
    world there, while the lidar keeps reading the true world.
    """

    def __init__(self, world: Any, d_center: np.ndarray, d_axes: np.ndarray, d_angle: np.ndarray,
                 d_velocity: np.ndarray) -> None:
        self.n_obstacles = world.n_obstacles
        self.obstacle_centers = world.obstacle_centers + d_center
        self.obstacle_axes = np.maximum(world.obstacle_axes + d_axes, MIN_SEMI_AXIS)
        self.obstacle_max_axis = self.obstacle_axes.max(axis=1) if self.n_obstacles else np.empty(0)
        self.obstacle_angles = world.obstacle_angles + d_angle
        self.obstacle_velocities = world.obstacle_velocities + d_velocity
        self.obstacle_rows = [tuple(r) for r in np.hstack([self.obstacle_velocities, self.obstacle_axes]).tolist()]


# ------------------------------------------------------------------------ the runtime model
class DisturbanceModel:
    """The disturbances of one env, episode after episode: draws, command path, observation path.

    The env calls :meth:`reset` at every reset (it returns the true vehicle parameters for the
    world), :meth:`actuate` on the commands of every step, :meth:`obstacle_map` for what the
    map sensor reports, and :meth:`perturb` on every built observation, before its clip.
    """

    def __init__(self, config: Disturbances, nominal: Any) -> None:
        self.config = config
        self.nominal = nominal
        """The nominal :class:`~mca_gym.simulator.vehicle.VehicleParams` (what policies are given)."""
        self.rng: np.random.Generator | None = None
        self.true_params = nominal
        self.factors = {name: getattr(config, name) for name in _FACTORS}
        """This episode's wheelbase_scale, steering_gain and speed_gain."""
        self._queues: list[deque] = []
        self._map_offsets: tuple[np.ndarray, ...] | None = None

    def reset(self, seed: int | None, env_seed: int | None, n_vehicles: int, n_obstacles: int) -> Any:
        """Start an episode; returns the true vehicle parameters the world must use.

        ``seed`` is the seed given to the env's reset (None: keep drawing from the same
        generator); ``env_seed`` the env's own seed, used when no generator exists yet.
        """
        if seed is not None:
            self.rng = disturbance_rng(seed)
        elif self.rng is None:
            self.rng = disturbance_rng(env_seed)
        cfg, rng = self.config, self.rng
        for name in _FACTORS:
            span = getattr(cfg, name + "_range")
            self.factors[name] = float(rng.uniform(span[0], span[1])) if span is not None else getattr(cfg, name)
        scale = self.factors["wheelbase_scale"]
        self.true_params = (
            self.nominal if scale == 1.0 else dataclasses.replace(self.nominal, wheelbase=self.nominal.wheelbase * scale)
        )
        k = cfg.actuator_delay_steps
        self._queues = [deque([(0.0, 0.0)] * k) for _ in range(n_vehicles)] if k else []
        self._map_offsets = None
        if cfg.map_noise_std or cfg.map_angle_noise_std:
            self._map_offsets = self._draw_map(n_obstacles)
        return self.true_params

    def _draw_map(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cfg, rng = self.config, self.rng
        return (
            rng.normal(0.0, cfg.map_noise_std, (n, 2)),
            rng.normal(0.0, cfg.map_noise_std, (n, 2)),
            rng.normal(0.0, cfg.map_angle_noise_std, n),
        )

    # ---------------------------------------------------------------- actuation
    def actuate(self, commands: list[tuple[float, float]]) -> list[tuple[float, float]]:
        """The commands (m/s, rad) of every vehicle as they reach the wheels (module docstring)."""
        cfg, p = self.config, self.nominal
        out = list(commands)
        if cfg.action_noise_std:
            noise = self.rng.normal(0.0, cfg.action_noise_std, (len(out), 2))
            half_span = 0.5 * (p.v_max - p.v_min)
            out = [
                (min(max(v + half_span * n0, p.v_min), p.v_max), min(max(g + p.gamma_max * n1, -p.gamma_max), p.gamma_max))
                for (v, g), (n0, n1) in zip(out, noise.tolist())
            ]
        if self._queues:
            delayed = []
            for queue, command in zip(self._queues, out):
                queue.append(command)
                delayed.append(queue.popleft())
            out = delayed
        v_gain, g_gain, bias = self.factors["speed_gain"], self.factors["steering_gain"], cfg.steering_bias
        if v_gain != 1.0 or g_gain != 1.0 or bias:
            out = [(v_gain * v, g_gain * g + bias) for v, g in out]
        return out

    # ------------------------------------------------------------------ sensing
    def obstacle_map(self, world: Any) -> ObstacleMap | None:
        """What the map sensor reports this step (None: the world's own ellipses)."""
        cfg = self.config
        if not cfg.map_active:
            return None
        n = world.n_obstacles
        if self._map_offsets is not None and cfg.map_noise_per_step:
            self._map_offsets = self._draw_map(n)
        if self._map_offsets is None:
            d_center = d_axes = np.zeros((n, 2))
            d_angle = np.zeros(n)
        else:
            d_center, d_axes, d_angle = self._map_offsets
        d_velocity = (
            self.rng.normal(0.0, cfg.obstacle_velocity_noise_std, (n, 2)) if cfg.obstacle_velocity_noise_std else 0.0
        )
        return ObstacleMap(world, d_center, d_axes, d_angle, d_velocity)

    def perturb(self, flat: np.ndarray, sl: Mapping[str, slice], max_range: float) -> None:
        """Localisation and lidar noise on built observations ``flat`` ((size,) or (n, size)), in place.

        A localisation error (e, delta) in the ego frame maps an ego-frame point p to
        R(-delta)(p - e), a direction angle phi to phi - delta and a velocity u to R(-delta) u:
        exactly what expressing the world-frame quantities from the erroneous pose gives (the
        error is isotropic, so drawing e in the ego frame or the world frame is the same).
        """
        cfg = self.config
        rows = flat.reshape(-1, flat.shape[-1])
        if cfg.pose_active:
            for row in rows:
                self._relocalise(row, sl)
        if cfg.lidar_active:
            lidar = rows[:, sl["lidar"]]
            if cfg.lidar_noise_std:
                lidar += self.rng.normal(0.0, cfg.lidar_noise_std, lidar.shape)
            if cfg.lidar_dropout:
                lidar[self.rng.random(lidar.shape) < cfg.lidar_dropout] = max_range
            np.clip(lidar, 0.0, max_range, out=lidar)
            rows[:, sl["lidar"]] = lidar

    def _relocalise(self, row: np.ndarray, sl: Mapping[str, slice]) -> None:
        cfg, rng = self.config, self.rng
        ex, ey = rng.normal(0.0, cfg.pose_noise_std, 2) if cfg.pose_noise_std else (0.0, 0.0)
        delta = float(rng.normal(0.0, cfg.heading_noise_std)) if cfg.heading_noise_std else 0.0
        c, s = math.cos(delta), math.sin(delta)
        c2, s2 = c * c - s * s, 2.0 * s * c

        def points(block: np.ndarray) -> None:  # (m, >=2): columns 0, 1 are ego-frame points
            x, y = block[:, 0] - ex, block[:, 1] - ey
            block[:, 0], block[:, 1] = c * x + s * y, c * y - s * x

        def turn(block: np.ndarray, i: int, cc: float, ss: float) -> None:  # columns i, i+1 rotated by -angle
            x, y = block[:, i].copy(), block[:, i + 1].copy()
            block[:, i], block[:, i + 1] = cc * x + ss * y, cc * y - ss * x

        for name in ("waypoint", "next_waypoint", "target"):
            if name in sl:
                block = row[sl[name]].reshape(1, -1)
                points(block)
                turn(block, 2, c, s)  # (cos, sin) of theta_T - theta
                row[sl[name]] = block.ravel()
        if "target_velocity" in sl:
            block = row[sl["target_velocity"]].reshape(1, 2)
            turn(block, 0, c, s)
            row[sl["target_velocity"]] = block.ravel()
        if "neighbours" in sl:
            block = row[sl["neighbours"]].reshape(-1, 4)
            points(block)
            turn(block, 2, c, s)
            row[sl["neighbours"]] = block.ravel()
        if "obstacles" in sl:
            block = row[sl["obstacles"]].reshape(-1, 8)
            real = row[sl["obstacle_mask"]] > 0.5
            if real.any():
                sub = block[real]
                points(sub)
                turn(sub, 2, c2, s2)  # cos, sin of 2(Omega - theta): the doubled angle turns by -2 delta
                turn(sub, 6, c, s)
                block[real] = sub
                row[sl["obstacles"]] = block.ravel()


class LeaderLink:
    """The leader's state as the followers receive it: ``delay`` steps late, each message lost with ``loss``.

    :meth:`send` is given the leader's record of every step and returns the newest record
    that has arrived (the first record of the episode is known to every follower at the start).
    """

    def __init__(self, delay: int, loss: float, rng: np.random.Generator, first: Any) -> None:
        self.delay, self.loss, self.rng = int(delay), float(loss), rng
        self._in_flight: deque = deque()
        self.received = first

    def send(self, record: Any) -> Any:
        """Post this step's record; the newest record that reached the followers."""
        lost = bool(self.loss) and bool(self.rng.random() < self.loss)
        self._in_flight.append(None if lost else record)
        if len(self._in_flight) > self.delay:
            arrived = self._in_flight.popleft()
            if arrived is not None:
                self.received = arrived
        return self.received

