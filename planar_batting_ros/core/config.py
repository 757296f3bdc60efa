"""The world's configuration: table, bat, goal, camera, objects and serve (DESIGN §3).

Defaults live here, once; ``config/world.yaml`` mirrors them (a test checks that they agree) and
:func:`load_world_config` reads such a file, overriding only the keys it names. Every value is
checked by ``validate()``; a bad value raises :class:`ConfigError` naming the key and the allowed
range.

Conventions: SI units, world frame at the bat joint, x right, y up. A wall is a segment from
``start`` to ``end`` with the table's interior on its right (the walls are listed clockwise).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from planar_batting_ros.errors import ConfigError


def require(ok: bool, key: str, allowed: str, value) -> None:
    """Raise :class:`ConfigError` naming ``key`` and what is allowed unless ``ok``."""
    if not ok:
        raise ConfigError(f"{key} must be {allowed}, got {value!r}")


@dataclass(frozen=True)
class Wall:
    name: str
    start: tuple[float, float]
    end: tuple[float, float]

    @property
    def inward_normal(self) -> np.ndarray:
        """(2,) unit normal pointing into the table (the right of start -> end)."""
        d = np.subtract(self.end, self.start)
        return np.array([d[1], -d[0]]) / np.hypot(*d)

    @property
    def offset(self) -> float:
        """``c`` in the wall's half-plane ``inward_normal . p >= c``."""
        return float(self.inward_normal @ np.asarray(self.start))


@dataclass(frozen=True)
class BatConfig:
    """A revolute arm with its joint at the origin; theta = 0 points along +x."""

    length: float = 6.5  # DESIGN §3: its sweep keeps clear of the goal
    angle_min: float = -math.pi / 6
    angle_max: float = math.pi / 6
    velocity_limit: float = 1.0  # [rad/s]
    acceleration_limit: float = 4.0  # [rad/s^2]

    def validate(self, prefix: str = "bat") -> None:
        require(self.length > 0, f"{prefix}.length", "> 0 [m]", self.length)
        require(-math.pi / 2 < self.angle_min < self.angle_max < math.pi / 2,
                 f"{prefix}.angle_min/angle_max", "-pi/2 < angle_min < angle_max < pi/2 [rad]",
                 (self.angle_min, self.angle_max))
        require(self.velocity_limit > 0, f"{prefix}.velocity_limit", "> 0 [rad/s]",
                 self.velocity_limit)
        require(self.acceleration_limit > 0, f"{prefix}.acceleration_limit", "> 0 [rad/s^2]",
                 self.acceleration_limit)


@dataclass(frozen=True)
class GoalConfig:
    center: tuple[float, float] = (7.0, 3.0)
    radius: float = 0.8  # drawn radius [m]; passes are counted per delta
    deltas: tuple[float, ...] = tuple(round(0.07 + 0.01 * i, 2) for i in range(9))

    def validate(self, prefix: str = "goal") -> None:
        require(self.radius > 0, f"{prefix}.radius", "> 0 [m]", self.radius)
        require(len(self.deltas) > 0 and all(d > 0 for d in self.deltas), f"{prefix}.deltas",
                 "a non-empty list of distances > 0 [m]", self.deltas)


@dataclass(frozen=True)
class CameraConfig:
    """A planar pinhole camera at ``center`` looking along ``direction`` (its optical axis,
    any non-zero vector; normalised in :attr:`axis`). Its screen axis is the optical axis
    turned +90 degrees; a point at depth ``d`` along the axis and offset ``s`` along the screen
    axis images at ``u = f s / d``, on a screen ``u in [-h, h]``."""

    name: str = "side"
    center: tuple[float, float] = (-8.0, 2.5)
    direction: tuple[float, float] = (1.0, 0.0)
    focal_length: float = 1.5
    screen_half_width: float = 1.0
    noise_stddev: float = 0.01  # endpoint noise [screen units]
    rate: float = 50.0  # [Hz]

    @property
    def axis(self) -> tuple[float, float]:
        """(cos, sin) of the optical axis's direction in the world."""
        length = math.hypot(*self.direction)
        return self.direction[0] / length, self.direction[1] / length

    def validate(self, prefix: str = "camera") -> None:
        require(self.focal_length > 0, f"{prefix}.focal_length", "> 0", self.focal_length)
        require(self.screen_half_width > 0, f"{prefix}.screen_half_width", "> 0",
                 self.screen_half_width)
        require(self.noise_stddev >= 0, f"{prefix}.noise_stddev", ">= 0", self.noise_stddev)
        require(0 < self.rate <= 1000, f"{prefix}.rate", "in (0, 1000] [Hz]", self.rate)
        require(math.hypot(*self.direction) > 0, f"{prefix}.direction", "a non-zero vector",
                 self.direction)


def _default_cameras() -> tuple[CameraConfig, ...]:
    """DESIGN §3: ``side`` looking along +x, ``overhead`` above the glass ceiling looking
    down, both 50 Hz on the same instants with endpoint noise 0.01."""
    return (CameraConfig("side", (-8.0, 2.5), (1.0, 0.0), 1.5),
            CameraConfig("overhead", (4.1, 14.0), (0.0, -1.0), 1.2))


@dataclass(frozen=True)
class ServeConfig:
    """The distribution new objects are drawn from (uniform in each box, shape uniform)."""

    x_range: tuple[float, float] = (1.0, 6.0)  # over the bat
    y_range: tuple[float, float] = (3.0, 7.0)
    speed_range: float = 0.5  # each velocity component in [-s, s] [m/s]
    spin_range: float = 1.0  # angular velocity in [-w, w] [rad/s]
    delay_after_drain: float = 2.0  # [s]

    def validate(self, prefix: str = "serve") -> None:
        for key, (lo, hi) in (("x_range", self.x_range), ("y_range", self.y_range)):
            require(lo <= hi, f"{prefix}.{key}", "[low, high] with low <= high", (lo, hi))
        require(self.speed_range >= 0, f"{prefix}.speed_range", ">= 0 [m/s]", self.speed_range)
        require(self.spin_range >= 0, f"{prefix}.spin_range", ">= 0 [rad/s]", self.spin_range)
        require(self.delay_after_drain >= 0, f"{prefix}.delay_after_drain", ">= 0 [s]",
                 self.delay_after_drain)


def _default_walls() -> tuple[Wall, ...]:
    return (Wall("left", (-0.3, -5.0), (-0.3, 8.0)),
            Wall("ceiling", (-0.3, 8.0), (8.5, 8.0)),
            Wall("right", (8.5, 8.0), (8.5, -5.0)))


@dataclass(frozen=True)
class WorldConfig:
    gravity: tuple[float, float] = (0.0, -1.0)  # [m/s^2], an inclined table
    restitution: float = 0.95  # e
    tangential_restitution: float = 0.75  # e_t
    friction: float = 0.8  # mu
    impulse_noise_stddev: float = 1e-4  # Eq. (6), per impulse component [N s]
    # Approach speeds below this are treated as resting contact (plastic, no bounce) so that a
    # body settles instead of chattering forever [m/s].
    resting_speed: float = 0.01
    walls: tuple[Wall, ...] = field(default_factory=_default_walls)
    drain_height: float = -5.0  # a centre of mass below this has left the table [m]
    density: float = 0.0025  # areal density of the objects [kg/m^2]
    bat: BatConfig = field(default_factory=BatConfig)
    goal: GoalConfig = field(default_factory=GoalConfig)
    cameras: tuple[CameraConfig, ...] = field(default_factory=_default_cameras)
    serve: ServeConfig = field(default_factory=ServeConfig)
    trial_duration: float = 200.0  # [s]

    def table_box(self) -> tuple[float, float, float, float]:
        """(x_low, x_high, y_low, y_high) of the table: the walls' extent, from the drain
        height up [m]."""
        xs = [p[0] for w in self.walls for p in (w.start, w.end)]
        ys = [p[1] for w in self.walls for p in (w.start, w.end)]
        return min(xs), max(xs), self.drain_height, max(ys)

    def camera(self, name: str) -> CameraConfig:
        """The camera called ``name``; :class:`ConfigError` listing the names otherwise."""
        for camera in self.cameras:
            if camera.name == name:
                return camera
        raise ConfigError(f"no camera named {name!r} in the world; its cameras: "
                          f"{', '.join(c.name for c in self.cameras)}")

    def validate(self) -> WorldConfig:
        require(0 <= self.restitution <= 1, "restitution", "in [0, 1]", self.restitution)
        require(-1 <= self.tangential_restitution <= 1, "tangential_restitution", "in [-1, 1]",
                 self.tangential_restitution)
        require(self.friction >= 0, "friction", ">= 0", self.friction)
        require(self.impulse_noise_stddev >= 0, "impulse_noise_stddev", ">= 0 [N s]",
                 self.impulse_noise_stddev)
        require(self.resting_speed >= 0, "resting_speed", ">= 0 [m/s]", self.resting_speed)
        require(self.density > 0, "density", "> 0 [kg/m^2]", self.density)
        require(self.trial_duration > 0, "trial_duration", "> 0 [s]", self.trial_duration)
        require(len(self.walls) > 0, "walls", "a non-empty list", self.walls)
        for i, wall in enumerate(self.walls):
            require(wall.start != wall.end, f"walls[{i}]", "a segment with start != end",
                     wall.start)
        self.bat.validate()
        self.goal.validate()
        require(len(self.cameras) > 0, "cameras", "a non-empty list of cameras", self.cameras)
        names = [camera.name for camera in self.cameras]
        for i, camera in enumerate(self.cameras):
            camera.validate(f"cameras[{i}]")
        require(len(set(names)) == len(names), "cameras", "cameras with distinct names", names)
        self.serve.validate()
        return self


_SECTIONS = {"bat": BatConfig, "goal": GoalConfig, "serve": ServeConfig}
_LISTS = {"walls": Wall, "cameras": CameraConfig}
OLD_CAMERA_FORM = ("the world file's 'camera:' section is the old one-camera form; write "
                   "'cameras:', a list of named cameras, e.g. cameras: [{name: side, center: "
                   "[-8.0, 2.5], direction: [1.0, 0.0], focal_length: 1.5, noise_stddev: 0.1}]")


def _as_tuple(value):
    return tuple(_as_tuple(v) for v in value) if isinstance(value, list) else value


def _build(cls, data: dict, prefix: str):
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix or 'the file'} must be a mapping, got {data!r}")
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(known))
    if cls is WorldConfig and "camera" in unknown:
        raise ConfigError(OLD_CAMERA_FORM)
    if unknown:
        raise ConfigError(f"unknown key {prefix}{unknown[0]!r}; allowed: {', '.join(known)}")
    values = {}
    for key, value in data.items():
        if key in _SECTIONS and cls is WorldConfig:
            values[key] = _build(_SECTIONS[key], value, f"{key}.")
        elif key in _LISTS and cls is WorldConfig:
            if not isinstance(value, list):
                raise ConfigError(f"{key} must be a list, got {value!r}")
            values[key] = tuple(_build(_LISTS[key], item, f"{key}[{i}].")
                                for i, item in enumerate(value))
        else:
            values[key] = _as_tuple(value)
    try:
        return cls(**values)
    except TypeError as error:
        raise ConfigError(f"{prefix or 'world config'}: {error}") from None


def world_config_from_dict(data: dict) -> WorldConfig:
    """Build and validate a :class:`WorldConfig` from a (partial) mapping, e.g. parsed YAML."""
    return _build(WorldConfig, data or {}, "").validate()


def load_world_config(path: str | Path | None = None) -> WorldConfig:
    """Read a world YAML file (``None``: the defaults) and validate it."""
    if path is None:
        return WorldConfig().validate()
    try:
        text = Path(path).read_text()
    except OSError as error:
        raise ConfigError(f"cannot read world config {path}: {error.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise ConfigError(f"{path} is not valid YAML: {error}") from None
    return world_config_from_dict(data)


def world_config_to_dict(config: WorldConfig) -> dict:
    """The inverse of :func:`world_config_from_dict`, with lists in place of tuples."""
    def plain(value):
        if isinstance(value, tuple):
            return [plain(v) for v in value]
        return value
    out = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = {k: plain(v) for k, v in dataclasses.asdict(value).items()}
        elif f.name in _LISTS:
            out[f.name] = [{k: plain(v) for k, v in dataclasses.asdict(w).items()} for w in value]
        else:
            out[f.name] = plain(value)
    return out
