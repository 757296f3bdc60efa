"""The world's configuration: table, bat, goal, cameras, objects and serve (DESIGN §3).

Defaults live here, once; ``config/world.yaml`` mirrors them (a test checks that they agree) and
:func:`load_world_config` reads such a file. Every value is checked by ``validate()``; a bad
value raises :class:`ConfigError` with one line naming the key by its path (``bat.length``,
``goal.deltas[1]``, ``cameras[1].direction``) and what is allowed.

What a world file may hold:

- A mapping of the keys of :class:`WorldConfig`; any key left out takes its default, and an
  empty file (or one of comments only) is the default world. A file that is not a mapping, an
  unknown key, or a key given twice is an error.
- ``bat``, ``goal`` and ``serve`` are mappings; the keys they leave out take their defaults.
- ``walls`` and ``cameras`` are lists that replace the default list whole. A wall names all of
  ``name``, ``start`` and ``end``; a camera names at least ``name``, ``center`` and
  ``direction`` (the rest default as in :class:`CameraConfig`).
- Numbers are finite: NaN and infinities are refused, and so are booleans (YAML reads ``yes``
  and ``on`` as booleans). Integers are fine where a float is wanted (``rate: 50``). PyYAML
  reads ``1e-4`` as text (YAML 1.1 wants a dot and a signed exponent): write ``1.0e-4``.
- Points, vectors and ranges are pairs ``[a, b]``.

The old one-camera form (a ``camera:`` section) gets :data:`OLD_CAMERA_FORM`.

Conventions: SI units, world frame at the bat joint, x right, y up. A wall is a segment from
``start`` to ``end`` with the table's interior on its right (the walls are listed clockwise).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from planar_batting_ros.errors import ConfigError

# A camera's name is a token of its topic, camera/<name>/segment: ROS 2 allows letters, digits
# and underscores there, and no digit first. We also want a letter first (a leading underscore
# reads as a private name).
CAMERA_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
SHOWN_VALUE_CHARACTERS = 80  # an error quotes at most this much of the bad value


def require(ok: bool, key: str, allowed: str, value) -> None:
    """Raise :class:`ConfigError` naming ``key`` and what is allowed unless ``ok``.

    The message is one line: the value is quoted by its ``repr`` (which escapes line breaks),
    cut to :data:`SHOWN_VALUE_CHARACTERS`.
    """
    if not ok:
        shown = repr(value)
        if len(shown) > SHOWN_VALUE_CHARACTERS:
            shown = shown[:SHOWN_VALUE_CHARACTERS - 3] + "..."
        hint = ""
        if isinstance(value, str) and _reads_as_number(value):
            hint = " (YAML reads it as text: write the number with a dot, e.g. 1.0e-4)"
        raise ConfigError(f"{key} must be {allowed}, got {shown}{hint}")


def _reads_as_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def is_number(value) -> bool:
    """A finite int or float. Booleans are not numbers, though Python counts them as ints."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an int too large for a float
        return False


def is_pair(value) -> bool:
    """A point, vector or range: two finite numbers."""
    return isinstance(value, (tuple, list)) and len(value) == 2 and all(map(is_number, value))


def require_number(value, key: str, allowed: str = "", ok=lambda v: True) -> None:
    """Require a finite number for which ``ok`` holds; ``allowed`` says which, with units."""
    require(is_number(value) and ok(value), key, f"a finite number {allowed}".rstrip(), value)


def require_pair(value, key: str, what: str = "[x, y] of finite numbers [m]") -> None:
    require(is_pair(value), key, f"a pair {what}", value)


def require_range(value, key: str, units: str) -> None:
    require(is_pair(value) and value[0] <= value[1], key,
            f"a pair [low, high] of finite numbers with low <= high {units}", value)


@dataclass(frozen=True)
class Wall:
    """A segment of the table's border; in a world file each wall names all three keys."""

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

    def validate(self, prefix: str = "wall") -> None:
        require(isinstance(self.name, str) and self.name != "", f"{prefix}.name",
                 "a non-empty string", self.name)
        require_pair(self.start, f"{prefix}.start")
        require_pair(self.end, f"{prefix}.end")
        require(tuple(self.start) != tuple(self.end), f"{prefix}.start and {prefix}.end",
                 "two different points (a wall is a segment)", self.start)


@dataclass(frozen=True)
class BatConfig:
    """A revolute arm with its joint at the origin; theta = 0 points along +x."""

    length: float = 6.5  # DESIGN §3: its sweep keeps clear of the goal
    angle_min: float = -math.pi / 6
    angle_max: float = math.pi / 6
    velocity_limit: float = 1.0  # [rad/s]
    acceleration_limit: float = 4.0  # [rad/s^2]

    def validate(self, prefix: str = "bat") -> None:
        require_number(self.length, f"{prefix}.length", "> 0 [m]", lambda v: v > 0)
        for key in ("angle_min", "angle_max"):
            require_number(getattr(self, key), f"{prefix}.{key}", "in (-pi/2, pi/2) [rad]",
                           lambda v: abs(v) < math.pi / 2)
        require(self.angle_min < self.angle_max, f"{prefix}.angle_min and {prefix}.angle_max",
                 "angle_min < angle_max [rad]", (self.angle_min, self.angle_max))
        require_number(self.velocity_limit, f"{prefix}.velocity_limit", "> 0 [rad/s]",
                       lambda v: v > 0)
        require_number(self.acceleration_limit, f"{prefix}.acceleration_limit",
                       "> 0 [rad/s^2]", lambda v: v > 0)


@dataclass(frozen=True)
class GoalConfig:
    center: tuple[float, float] = (7.0, 3.0)
    radius: float = 0.8  # drawn radius [m]; passes are counted per delta
    deltas: tuple[float, ...] = tuple(round(0.07 + 0.01 * i, 2) for i in range(9))

    def validate(self, prefix: str = "goal") -> None:
        require_pair(self.center, f"{prefix}.center")
        require_number(self.radius, f"{prefix}.radius", "> 0 [m]", lambda v: v > 0)
        require(isinstance(self.deltas, (tuple, list)) and len(self.deltas) > 0,
                 f"{prefix}.deltas", "a non-empty list of distances > 0 [m]", self.deltas)
        for i, delta in enumerate(self.deltas):
            require_number(delta, f"{prefix}.deltas[{i}]", "> 0 [m]", lambda v: v > 0)


@dataclass(frozen=True)
class CameraConfig:
    """A planar pinhole camera at ``center`` looking along ``direction`` (its optical axis,
    any non-zero vector; normalised in :attr:`axis`). Its screen axis is the optical axis
    turned +90 degrees; a point at depth ``d`` along the axis and offset ``s`` along the screen
    axis images at ``u = f s / d``, on a screen ``u in [-h, h]``.

    A camera of a world file names at least ``name``, ``center`` and ``direction``; the keys it
    leaves out take the defaults below (focal length 1.5, screen half-width 1.0, endpoint noise
    0.01, 50 Hz). ``name`` is letters, digits and underscores, a letter first: the camera
    publishes ``camera/<name>/segment``.
    """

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
        require(isinstance(self.name, str) and CAMERA_NAME.fullmatch(self.name) is not None,
                 f"{prefix}.name", "a name of letters, digits and underscores starting with a "
                 "letter (it is a topic name token: camera/<name>/segment)", self.name)
        require_pair(self.center, f"{prefix}.center")
        require(is_pair(self.direction) and math.hypot(*self.direction) > 0,
                 f"{prefix}.direction", "a pair [x, y] of finite numbers, not both 0",
                 self.direction)
        require_number(self.focal_length, f"{prefix}.focal_length", "> 0", lambda v: v > 0)
        require_number(self.screen_half_width, f"{prefix}.screen_half_width", "> 0",
                       lambda v: v > 0)
        require_number(self.noise_stddev, f"{prefix}.noise_stddev", ">= 0 [screen units]",
                       lambda v: v >= 0)
        require_number(self.rate, f"{prefix}.rate", "in (0, 1000] [Hz]", lambda v: 0 < v <= 1000)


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
        require_range(self.x_range, f"{prefix}.x_range", "[m]")
        require_range(self.y_range, f"{prefix}.y_range", "[m]")
        require_number(self.speed_range, f"{prefix}.speed_range", ">= 0 [m/s]",
                       lambda v: v >= 0)
        require_number(self.spin_range, f"{prefix}.spin_range", ">= 0 [rad/s]",
                       lambda v: v >= 0)
        require_number(self.delay_after_drain, f"{prefix}.delay_after_drain", ">= 0 [s]",
                       lambda v: v >= 0)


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
        require_pair(self.gravity, "gravity", "[x, y] of finite numbers [m/s^2]")
        require_number(self.restitution, "restitution", "in [0, 1]", lambda v: 0 <= v <= 1)
        require_number(self.tangential_restitution, "tangential_restitution", "in [-1, 1]",
                       lambda v: -1 <= v <= 1)
        require_number(self.friction, "friction", ">= 0", lambda v: v >= 0)
        require_number(self.impulse_noise_stddev, "impulse_noise_stddev", ">= 0 [N s]",
                       lambda v: v >= 0)
        require_number(self.resting_speed, "resting_speed", ">= 0 [m/s]", lambda v: v >= 0)
        require_number(self.drain_height, "drain_height", "[m]")
        require_number(self.density, "density", "> 0 [kg/m^2]", lambda v: v > 0)
        require_number(self.trial_duration, "trial_duration", "> 0 [s]", lambda v: v > 0)
        _validate_list(self.walls, Wall, "walls", "walls")
        self.bat.validate()
        self.goal.validate()
        _validate_list(self.cameras, CameraConfig, "cameras", "cameras")
        self.serve.validate()
        self._validate_serve_on_the_table()
        return self

    def _validate_serve_on_the_table(self) -> None:
        """Serves fall within the walls' extent and above the drain: a box off the table would
        drain every object at once, or leave nowhere clear to place one (a runtime error)."""
        x_low, x_high, y_low, y_high = self.table_box()
        (x0, x1), (y0, y1) = self.serve.x_range, self.serve.y_range
        require(x_low <= x0 and x1 <= x_high, "serve.x_range",
                f"within the walls, x in [{x_low:g}, {x_high:g}] [m]", self.serve.x_range)
        require(y_low < y0 and y1 <= y_high, "serve.y_range",
                f"above drain_height and within the walls, y in ({y_low:g}, {y_high:g}] [m]",
                self.serve.y_range)


def _validate_list(items, kind, key: str, what: str) -> None:
    """A non-empty list of ``kind``, each valid, with distinct names."""
    require(isinstance(items, (tuple, list)) and len(items) > 0
            and all(isinstance(item, kind) for item in items), key, f"a non-empty list of {what}",
            items)
    for i, item in enumerate(items):
        item.validate(f"{key}[{i}]")
    first_index = {}
    for i, item in enumerate(items):
        j = first_index.setdefault(item.name, i)
        require(j == i, f"{key}[{j}].name and {key}[{i}].name", f"different ({what} have "
                 "distinct names)", item.name)


# -- reading world files ------------------------------------------------------------------------

_SECTIONS = {"bat": BatConfig, "goal": GoalConfig, "serve": ServeConfig}
_LISTS = {"walls": Wall, "cameras": CameraConfig}
# Keys an entry of a list must name (the rest take their defaults), and what an entry is called.
_REQUIRED = {Wall: ("name", "start", "end"), CameraConfig: ("name", "center", "direction")}
_ENTRY = {Wall: "wall", CameraConfig: "camera"}
OLD_CAMERA_FORM = ("the world file's 'camera:' section is the old one-camera form; write "
                   "'cameras:', a list of named cameras, e.g. cameras: [{name: side, center: "
                   "[-8.0, 2.5], direction: [1.0, 0.0], focal_length: 1.5, noise_stddev: 0.1}]")


def _key_path(prefix: str, key) -> str:
    """``bat`` + ``length`` -> ``bat.length``; a key that is not a plain name is quoted."""
    shown = key if isinstance(key, str) and key.isidentifier() else repr(key)
    return f"{prefix}.{shown}" if prefix else shown


def _plain(value):
    """YAML's lists as tuples (the dataclasses are frozen and hashable), integers as floats
    (users type ``2`` for 2.0); anything else as it is, for ``validate()`` to judge."""
    if isinstance(value, list):
        return tuple(_plain(v) for v in value)
    if type(value) is int and is_number(value):
        return float(value)
    return value


def _build(cls, data, path: str):
    """``cls`` from the mapping ``data`` found at ``path`` of the file (``""``: the file)."""
    known = [f.name for f in dataclasses.fields(cls)]
    require(isinstance(data, dict), path or "the world file",
            f"a mapping of keys among {', '.join(known)}", data)
    if cls is WorldConfig and "camera" in data:
        raise ConfigError(OLD_CAMERA_FORM)
    for key in data:
        if key not in known:
            raise ConfigError(f"unknown key {_key_path(path, key)}; the keys of "
                              f"{path or 'the world file'} are {', '.join(known)}")
    required = _REQUIRED.get(cls, ())
    for key in required:
        if key not in data:
            raise ConfigError(f"{_key_path(path, key)} is missing: a {_ENTRY[cls]} names "
                              f"{', '.join(required[:-1])} and {required[-1]}")
    values = {}
    for key, value in data.items():
        key_path = _key_path(path, key)
        if cls is WorldConfig and key in _SECTIONS:
            values[key] = _build(_SECTIONS[key], value, key_path)
        elif cls is WorldConfig and key in _LISTS:
            require(isinstance(value, list), key_path, f"a list of {key} (mappings)", value)
            values[key] = tuple(_build(_LISTS[key], item, f"{key_path}[{i}]")
                                for i, item in enumerate(value))
        elif key == "name":
            values[key] = value  # a name stays as written: ``3`` is refused, not made "3.0"
        else:
            values[key] = _plain(value)
    return cls(**values)


def world_config_from_dict(data: dict | None) -> WorldConfig:
    """Build and validate a :class:`WorldConfig` from a (partial) mapping, e.g. parsed YAML;
    ``None`` (an empty file) is the default world."""
    return _build(WorldConfig, {} if data is None else data, "").validate()


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, except that a key given twice in one mapping is an error (PyYAML
    keeps the last silently, so a second ``bat:`` would hide the first)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, (str, int, float, bool)) and key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"the key {key!r} is given twice", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def _yaml_problem(error: yaml.YAMLError) -> str:
    """One line for a YAML error (PyYAML's own message spans several, with a snippet): what it
    was reading and where, what went wrong and where."""
    parts = []
    for text, mark in ((getattr(error, "context", None), getattr(error, "context_mark", None)),
                       (getattr(error, "problem", None), getattr(error, "problem_mark", None))):
        if text:
            where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
            parts.append(f"{text}{where}")
    return " ".join(("; ".join(parts) or str(error)).split())


def load_world_config(path: str | Path | None = None) -> WorldConfig:
    """Read a world YAML file (``None``: the defaults) and validate it.

    Raises
    ------
    ConfigError
        One line: the file cannot be read, is not YAML, or holds a bad key or value.
    """
    if path is None:
        return WorldConfig().validate()
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as error:
        raise ConfigError(f"cannot read world config {path}: {error.strerror}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"cannot read world config {path}: not UTF-8 text") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as error:
        raise ConfigError(f"{path} is not valid YAML: {_yaml_problem(error)}") from None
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
