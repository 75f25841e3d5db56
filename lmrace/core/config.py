"""Typed, frozen parameter sets and their YAML loading.

Every number a user may want to change lives in one of these dataclasses, and its default
is defined once, there (the paper's values, with the paper author's bugs fixed). A
``--config FILE`` (the YAML files under the repository's ``configs/``: ``paper.yaml``,
``author.yaml``, ...) and repeatable ``--set section.key=value`` overrides are applied on
top, in that order.

A run configuration has four sections::

    vehicle    VehicleParams    the simulated car (single-track model, actuators, body)
    simulator  SimConfig        time step, sub-steps, integrator, time limit, seed
    lidar      LidarConfig      the scan simulator
    planner    <PlannerConfig>  the chosen planner's own dataclass (see ``planners/``)

A config file may also hold a ``planners`` section, one ``planner`` section per planner
name, so that one file can configure every planner of an experiment. Unknown keys and
values of the wrong type raise :class:`ConfigError` naming the key.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

import numpy as np
import yaml

from lmrace.errors import LmraceError

RUN_SECTIONS = ("vehicle", "simulator", "lidar", "planner")
"""The sections of a run configuration."""
PLANNERS_SECTION = "planners"
"""Config-file section holding one ``planner`` section per planner name."""


class ConfigError(LmraceError):
    """A configuration file or override is invalid (unknown key, wrong type, bad value)."""


Range = tuple[float | None, float | None]
"""Closed interval [low, high] a parameter must lie in (None: unbounded on that side)."""
MAGNITUDE_LIMIT = 1e6
"""Any number a configuration gives, without a range of its own, must be within +-this: a
value beyond it is a typing slip, never a physical setting."""


def check_ranges(obj: Any, prefix: str = "") -> None:
    """Check every numeric field of the dataclass ``obj`` against the ``RANGES`` of its class
    and its bases (``{field: (low, high)}``) or, without one, ±:data:`MAGNITUDE_LIMIT`.

    Raises:
        ConfigError: naming the first field out of range, its value and the range.
    """
    ranges: dict[str, Range] = {}
    for cls in reversed(type(obj).__mro__):  # a subclass's range replaces its base's
        ranges.update(cls.__dict__.get("RANGES", {}))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        dotted = f"{prefix}.{f.name}" if prefix else f.name
        if dataclasses.is_dataclass(value):
            check_ranges(value, dotted)
            continue
        if isinstance(value, bool) or not isinstance(value, int | float):
            continue
        low, high = ranges.get(f.name, (-MAGNITUDE_LIMIT, MAGNITUDE_LIMIT))
        if (low is not None and value < low) or (high is not None and value > high):
            lo = "-inf" if low is None else f"{low:g}"
            hi = "inf" if high is None else f"{high:g}"
            raise ConfigError(f"{dotted}: {value!r} is outside the sensible range [{lo}, {hi}]")


@dataclass(frozen=True)
class VehicleParams:
    """The simulated F1TENTH car: single-track dynamic model, actuators and body.

    Defaults are the F1TENTH gym values used by the paper, with its linear tyres; the
    ``saturating`` tyres of :mod:`lmrace.core.vehicle` make ``mu`` the road's friction.
    """

    mu: float = 1.0489
    """Tyre-road friction coefficient (-): with ``linear`` tyres it only scales the
    cornering stiffness (the paper's model: no force limit); with ``saturating`` tyres it
    is also the friction limit mu F_z of every axle and of the acceleration."""
    tyre: Literal["linear", "saturating"] = "linear"
    """Tyre model: ``linear`` (the paper's, force proportional to slip without bound) or
    ``saturating`` (Pacejka's Magic Formula under a friction ellipse, equal to ``linear``
    at small slip)."""
    tyre_shape: float = 1.5
    """Shape factor C of the Magic Formula (``saturating`` only): the lateral force peaks at
    mu F_z and falls to sin(C pi / 2) of it in a full slide (-)."""
    C_Sf: float = 4.718
    """Front cornering-stiffness coefficient (1/rad)."""
    C_Sr: float = 5.4562
    """Rear cornering-stiffness coefficient (1/rad)."""
    lf: float = 0.15875
    """Centre of gravity to front axle (m)."""
    lr: float = 0.17145
    """Centre of gravity to rear axle (m)."""
    h: float = 0.074
    """Height of the centre of gravity (m)."""
    m: float = 3.74
    """Mass (kg)."""
    I_z: float = 0.04712
    """Yaw moment of inertia (kg m^2)."""
    s_min: float = -0.4189
    """Minimum steering angle (rad)."""
    s_max: float = 0.4189
    """Maximum steering angle (rad)."""
    sv_min: float = -3.2
    """Minimum steering rate (rad/s)."""
    sv_max: float = 3.2
    """Maximum steering rate (rad/s)."""
    v_switch: float = 7.319
    """Speed above which positive acceleration is power limited (m/s)."""
    a_max: float = 9.51
    """Acceleration magnitude limit (m/s^2)."""
    v_min: float = -5.0
    """Minimum longitudinal speed (m/s)."""
    v_max: float = 20.0
    """Maximum longitudinal speed (m/s)."""
    length: float = 0.58
    """Body length used for collisions (m)."""
    width: float = 0.31
    """Body width used for collisions (m)."""
    g: float = 9.81
    """Gravitational acceleration (m/s^2)."""
    kinematic_speed: float = 0.5
    """Below this absolute speed the kinematic model replaces the dynamic one (m/s)."""
    steer_delay_steps: int = 2
    """Dynamics steps between a steering command and its use by the steering controller (-)."""
    steer_deadband: float = 1e-4
    """Steering error below which the bang-bang steering controller holds (rad)."""

    RANGES: typing.ClassVar[dict[str, Range]] = {
        "mu": (0.01, 3.0), "C_Sf": (0.01, 100.0), "C_Sr": (0.01, 100.0), "lf": (0.01, 2.0),
        "lr": (0.01, 2.0), "h": (0.0, 1.0), "m": (0.1, 100.0), "I_z": (1e-4, 10.0),
        "s_min": (-1.5, 0.0), "s_max": (0.0, 1.5), "sv_min": (-100.0, 0.0),
        "sv_max": (0.0, 100.0), "v_switch": (0.01, 100.0), "a_max": (0.01, 100.0),
        "v_min": (-100.0, 0.0), "v_max": (0.01, 100.0), "length": (0.01, 10.0),
        "width": (0.01, 10.0), "g": (0.1, 100.0), "kinematic_speed": (0.0, 10.0),
        "steer_delay_steps": (0, 100), "steer_deadband": (0.0, 0.1),
        "tyre_shape": (1.0, 1.99),
    }  # fmt: skip
    """Sensible ranges: a 1:10 car, and anything a bigger model car could be."""

    def __post_init__(self) -> None:
        positive = ("C_Sf", "C_Sr", "lf", "lr", "m", "I_z", "s_max", "sv_max", "a_max",
                    "v_max", "length", "width", "g")  # fmt: skip
        problems = [f"{name} must be > 0" for name in positive if not getattr(self, name) > 0]
        if not self.mu > 0:
            problems.append("mu must be > 0")
        if not self.h >= 0:
            problems.append("h must be >= 0")
        if not self.s_min < self.s_max or not self.sv_min < self.sv_max:
            problems.append("s_min < s_max and sv_min < sv_max are required")
        if not self.v_min < 0:
            problems.append("v_min must be < 0")
        if self.kinematic_speed < 0 or self.steer_delay_steps < 0 or self.steer_deadband < 0:
            problems.append("kinematic_speed, steer_delay_steps and steer_deadband must be >= 0")
        if problems:
            raise ValueError("; ".join(problems))

    @property
    def wheelbase(self) -> float:
        """Distance between the axles, lf + lr (m)."""
        return self.lf + self.lr


MAX_TIME_LIMIT = 3600.0
"""Longest lap time limit a run may ask for (s); traces are allocated for the whole limit."""


@dataclass(frozen=True)
class SimConfig:
    """The race loop: time stepping, laps, collisions and the run seed."""

    dt: float = 0.01
    """Dynamics step (s)."""
    substeps: int = 4
    """Dynamics steps per planner step; 4 x 0.01 s gives planners at 25 Hz (-)."""
    integrator: Literal["euler", "rk4"] = "euler"
    """Integration scheme of the vehicle model (the paper used explicit Euler)."""
    time_limit: float = 250.0
    """A lap still running after this time ends with status ``timeout`` (s)."""
    edge_points: int = 4
    """Collision test points per body edge, corners excluded (-)."""
    seed: int = 12345
    """Run seed: scan noise and random starts are derived from it (-)."""
    min_lap_fraction: float = 0.5
    """Fraction of the lap that must be covered before crossing the start counts (-)."""

    RANGES: typing.ClassVar[dict[str, Range]] = {
        "dt": (1e-4, 0.05),
        "substeps": (1, 100),
        "time_limit": (0.01, MAX_TIME_LIMIT),
        "edge_points": (0, 100),
        "seed": (0, 2**32 - 1),
        "min_lap_fraction": (0.01, 0.99),
    }
    """Sensible ranges: the single-track model needs dt <= 0.05 s to stay stable."""

    def __post_init__(self) -> None:
        problems = []
        if not self.dt > 0:
            problems.append(f"dt must be > 0 (got {self.dt})")
        if self.substeps < 1:
            problems.append(f"substeps must be >= 1 (got {self.substeps})")
        if not 0 < self.time_limit <= MAX_TIME_LIMIT:
            problems.append(
                f"time_limit must be in (0, {MAX_TIME_LIMIT:g}] s (got {self.time_limit})"
            )
        if self.seed < 0:
            problems.append(f"seed must be >= 0 (got {self.seed})")
        if self.edge_points < 0:
            problems.append(f"edge_points must be >= 0 (got {self.edge_points})")
        if not 0.0 < self.min_lap_fraction < 1.0:
            problems.append(f"min_lap_fraction must be in (0, 1) (got {self.min_lap_fraction})")
        if problems:
            raise ValueError("; ".join(problems))


@dataclass(frozen=True)
class LidarConfig:
    """The 2D LiDAR scan simulator."""

    num_beams: int = 1080
    """Number of beams (-)."""
    fov: float = 4.7
    """Field of view, centred on the heading (rad)."""
    max_range: float = 30.0
    """Range reported when no wall is hit (m)."""
    noise_std: float = 0.01
    """Standard deviation of the additive Gaussian range noise (m)."""

    RANGES: typing.ClassVar[dict[str, Range]] = {
        "num_beams": (1, 10_000),
        "fov": (0.0, 2.0 * math.pi),
        "max_range": (0.1, 200.0),
        "noise_std": (0.0, 1.0),
    }
    """Sensible ranges: real 2D LiDARs have at most a few thousand beams a scan."""

    def angles(self) -> typing.Any:
        """Nominal beam angles relative to the heading, shape (num_beams,), rad.

        Beam 0 is the rightmost at -fov/2, the last the leftmost at +fov/2.
        """

        return np.linspace(-self.fov / 2.0, self.fov / 2.0, self.num_beams)


@dataclass(frozen=True)
class PlannerConfig:
    """Base class of every planner's parameters."""


@dataclass(frozen=True)
class RunConfig:
    """Everything one run uses: the four sections, resolved."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    simulator: SimConfig = field(default_factory=SimConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict of every value (the ``params`` of a run's ``run.yaml``)."""
        return dataclasses.asdict(self)


# --------------------------------------------------------------------------- loading


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """Check ``value`` against the annotation ``tp`` and convert losslessly (int -> float)."""
    origin = get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a mapping, got {value!r}")
        return from_dict(tp, value, prefix=key)
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            raise ConfigError(f"{key}: {value!r} is not one of {', '.join(map(str, choices))}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, key)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{key}: invalid value {value!r}")
    if origin in (tuple, list):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        args = get_args(tp)
        item_type = args[0] if args else Any
        items = [_coerce(v, item_type, f"{key}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if tp is Any:
        return value
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{key}: expected true or false, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise ConfigError(f"{key}: expected an integer, got {value!r}")
    if tp is float:
        number = None
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            number = value
        elif isinstance(value, str):  # YAML 1.1 reads 1e-4 (no dot) as a string
            number = value
        if number is not None:
            try:
                result = float(number)
            except (ValueError, OverflowError):
                result = None
            if result is not None:
                if not math.isfinite(result):
                    raise ConfigError(f"{key}: must be a finite number, got {value!r}")
                return result
        raise ConfigError(f"{key}: expected a number, got {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{key}: expected a string, got {value!r}")
    raise ConfigError(f"{key}: unsupported type {_type_name(tp)}")


def from_dict(cls: type, data: dict[str, Any], prefix: str = "") -> Any:
    """Build the frozen dataclass ``cls`` from ``data``; unknown keys raise ConfigError.

    Args:
        cls: a dataclass type.
        data: mapping of field name to value; nested dataclass fields take mappings.
        prefix: dotted path of ``data`` for error messages (``"planner.localmap"``).
    """
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for key, value in data.items():
        dotted = f"{prefix}.{key}" if prefix else str(key)
        if key not in names:
            close = ", ".join(sorted(names))
            raise ConfigError(f"unknown key '{dotted}' (valid keys: {close})")
        kwargs[key] = _coerce(value, hints[key], dotted)
    try:
        obj = cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{prefix or cls.__name__}: {exc}") from None
    check_ranges(obj, prefix)
    return obj


def merge(obj: Any, data: dict[str, Any], prefix: str = "") -> Any:
    """Return a copy of the dataclass ``obj`` with the (nested) values of ``data`` replaced."""
    hints = get_type_hints(type(obj))
    names = {f.name for f in dataclasses.fields(obj) if f.init}
    changes = {}
    for key, value in data.items():
        dotted = f"{prefix}.{key}" if prefix else str(key)
        if key not in names:
            raise ConfigError(f"unknown key '{dotted}' (valid keys: {', '.join(sorted(names))})")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            changes[key] = merge(current, value, dotted)
        else:
            changes[key] = _coerce(value, hints[key], dotted)
    try:
        new = dataclasses.replace(obj, **changes)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{prefix or type(obj).__name__}: {exc}") from None
    check_ranges(new, prefix)
    return new


def read_yaml(path: Path) -> dict[str, Any]:
    """Read a YAML mapping; a missing, unreadable or malformed file raises ConfigError."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a UTF-8 text file") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"{path}:{where} malformed YAML") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    return data


def parse_override(text: str) -> tuple[list[str], Any]:
    """Split ``section.key=value`` into (["section", "key"], value), value parsed as YAML."""
    if "=" not in text:
        raise ConfigError(f"override '{text}' is not of the form section.key=value")
    dotted, raw = text.split("=", 1)
    parts = [p for p in dotted.strip().split(".") if p]
    if len(parts) < 2:
        raise ConfigError(f"override '{text}' must name a section and a key (e.g. planner.speed=4)")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return parts, value


def nest(parts: typing.Sequence[str], value: Any) -> dict[str, Any]:
    """``["a", "b"], v`` -> ``{"a": {"b": v}}``."""
    out: dict[str, Any] = {parts[-1]: value}
    for part in reversed(parts[:-1]):
        out = {part: out}
    return out


def deep_update(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``base`` with the (nested) entries of ``extra`` replacing its own."""
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_update(out[key], value)
        else:
            out[key] = value
    return out


def load_layers(
    config_file: Path | None = None,
    overrides: typing.Sequence[str] = (),
    planner_name: str | None = None,
    extra_sections: typing.Sequence[str] = (),
) -> dict[str, dict[str, Any]]:
    """The user's parameter layers, merged: ``config_file``, then the overrides.

    A config file holds any of the sections ``vehicle``, ``simulator``, ``lidar``,
    ``planner`` and ``planners`` (a mapping from planner name to that planner's section,
    applied before ``planner`` for the planner ``planner_name``; the others are ignored),
    plus the ``extra_sections`` a command accepts. Overrides are ``section.key=value``.

    Returns:
        section name -> mapping of the given values (defaults are not filled in).

    Raises:
        ConfigError: unreadable, empty or malformed file, unknown section, bad override.
    """
    sections = (*RUN_SECTIONS, *extra_sections)
    layers: dict[str, dict[str, Any]] = {name: {} for name in sections}
    if config_file is not None:
        user = read_yaml(config_file)
        if not user:
            raise ConfigError(f"{config_file}: empty configuration file")
        for section, values in user.items():
            if section not in (*sections, PLANNERS_SECTION):
                valid = ", ".join((*sections, PLANNERS_SECTION))
                raise ConfigError(f"{config_file}: unknown section '{section}' (valid: {valid})")
            if not isinstance(values, dict):
                raise ConfigError(f"{config_file}: section '{section}' must be a mapping")
        per_planner = user.get(PLANNERS_SECTION, {})
        for name, values in per_planner.items():
            if not isinstance(values, dict):
                raise ConfigError(
                    f"{config_file}: {PLANNERS_SECTION}.{name} must be a mapping of that "
                    "planner's parameters"
                )
        if planner_name is not None and planner_name in per_planner:
            layers["planner"] = deep_update(layers["planner"], per_planner[planner_name])
        for section in sections:
            layers[section] = deep_update(layers[section], user.get(section, {}))
    for text in overrides:
        parts, value = parse_override(text)
        if parts[0] not in sections:
            valid = ", ".join(sections)
            raise ConfigError(f"override '{text}': unknown section '{parts[0]}' (valid: {valid})")
        layers = deep_update(layers, nest(parts, value))
    return layers


def run_config_from_dict(planner_cls: type[PlannerConfig], data: dict[str, Any]) -> RunConfig:
    """A :class:`RunConfig` from nested values (missing values take their defaults)."""
    return RunConfig(
        vehicle=from_dict(VehicleParams, data.get("vehicle", {}), "vehicle"),
        simulator=from_dict(SimConfig, data.get("simulator", {}), "simulator"),
        lidar=from_dict(LidarConfig, data.get("lidar", {}), "lidar"),
        planner=from_dict(planner_cls, data.get("planner", {}), "planner"),
    )


def load_run_config(
    planner_cls: type[PlannerConfig],
    config_file: Path | None = None,
    overrides: typing.Sequence[str] = (),
    planner_name: str | None = None,
) -> RunConfig:
    """Resolve a run configuration: the dataclass defaults, then ``config_file``, then the
    overrides (see :func:`load_layers`)."""
    return run_config_from_dict(
        planner_cls, load_layers(config_file, overrides, planner_name=planner_name)
    )
