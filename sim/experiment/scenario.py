"""Scenarios: TOML files, validated against one schema before anything is compiled.

Every value has a type, a range and a default; unknown keys get a "did you mean"
suggestion; cross-field rules (a timestep that divides the control period, laps only on a
closed track) are checked after the fields. Errors are ``InputError``s naming the file and
the key. ``--set key=value`` overrides go through the same checks.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import math
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from emrac import ACTUATOR_MODELS
from sim.physics.tyres import TYRE_MODES
from tracks import InputError
from tracks.errors import read_text

from .settings import Settings, build_settings


@dataclass(frozen=True)
class Field:
    """One scenario value: its ``kind`` ("float", "int", "bool", "str", "floats",
    "patches", "options": a free table of keyword arguments), default, range and, for
    strings, the allowed choices."""

    kind: str
    default: Any
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] | None = None
    unit: str = ""

    def describe(self) -> str:
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        what = {"float": "a number", "int": "an integer", "bool": "true or false",
                "str": "a string", "floats": "a list of numbers",
                "patches": "a list of tables", "options": "a table"}[self.kind]
        if self.lo is not None or self.hi is not None:
            lo = "" if self.lo is None else f"{'(' if self.lo_open else '['}{self.lo:g}"
            hi = "" if self.hi is None else f"{self.hi:g}{')' if self.hi_open else ']'}"
            if self.lo is not None and self.hi is not None:
                what += f" in {lo}, {hi}"
            elif self.lo is not None:
                what += f" {'>' if self.lo_open else '≥'} {self.lo:g}"
            else:
                what += f" {'<' if self.hi_open else '≤'} {self.hi:g}"
        return what + (f" {self.unit}" if self.unit else "")


def _pos(default, unit="", hi=None):
    return Field("float", default, 0.0, hi, lo_open=True, unit=unit)


SCHEMA: dict[str, Any] = {
    "name": Field("str", "custom"),
    "description": Field("str", ""),
    "laps": Field("int", 1, 1, 1000),
    # a built-in name, package.module:Class or path/to/file.py:Class (sim.experiment.controllers)
    "controller": Field("str", "emrac"),
    "controller_options": Field("options", {}),
    "track": {
        "name": Field("str", "gaydon"),
        "smoothing": Field("float", 3.0, 0.0, 50.0, unit="m"),
        "verge": Field("float", 2.5, 0.0, 50.0, unit="m"),
        "hills": Field("float", 0.0, 0.0, 50.0, unit="m (0: flat)"),
        "banking": Field("float", 0.0, 0.0, 0.5, unit="rad (0: flat)"),
    },
    "speed": {
        "v_max": _pos(20.0, "m/s", 80.0),
        "v_start": _pos(10.0, "m/s", 80.0),
        "lateral_accel": _pos(1.5, "m/s²", 15.0),
        "accel": _pos(0.25, "m/s²", 10.0),
        "brake": _pos(0.4, "m/s²", 10.0),
        "friction_fraction": Field("float", 0.5, 0.0, 1.0, lo_open=True),
    },
    "simulation": {
        "timestep": Field("float", 0.002, 0.0, 0.01, lo_open=True, unit="s"),
        "control_period": Field("float", 0.01, 0.0, 0.1, lo_open=True, unit="s"),
        "time_limit": Field("float", 0.0, 0.0, 1e6, unit="s (0: automatic)"),
        "stall_speed": Field("float", 1.0, 0.0, 10.0, unit="m/s"),
        "stall_time": _pos(3.0, "s", 100.0),
    },
    "tyres": {
        "mode": Field("str", "mf", choices=TYRE_MODES),
        "params_file": Field("str", ""),
    },
    "friction": {
        "mu": Field("float", 1.0, 0.0, 2.0, lo_open=True),
        "patches": Field("patches", []),
    },
    "steering": {
        "mode": Field("str", "lag", choices=("lag", "none")),
        "delay": Field("float", 0.06, 0.0, 1.0, unit="s"),
        "lag": Field("float", 0.04, 0.0, 1.0, unit="s"),
    },
    "vehicle": {
        "model": Field("str", ""),
    },
    "controller_model": {
        "mass": _pos(1600.0, "kg", 1e5),
        "yaw_inertia": _pos(2700.0, "kg·m²", 1e6),
        "lf": _pos(1.2, "m", 20.0),
        "lr": _pos(1.6, "m", 20.0),
        "cornering_stiffness_front": _pos(140e3, "N/rad", 1e7),
        "cornering_stiffness_rear": _pos(140e3, "N/rad", 1e7),
        "cornering_stiffness_scale": _pos(1.0, "", 100.0),
        "actuator_model": Field("str", "lag", choices=ACTUATOR_MODELS),
        "actuator_time_constant": Field("float", 0.1, 0.0, 1.0, unit="s"),
        "steer_limit": Field("float", 0.5, 0.0, 1.5, lo_open=True, unit="rad"),
        "steer_rate_limit": _pos(1.0, "rad/s", 100.0),
    },
    "design": {
        "state_weights": Field("floats", [0.0, 1.0, 2.0, 20.0, 0.0], 0.0, None),
        "input_weight": _pos(50.0, "", 1e9),
        "lyapunov_weight": _pos(1.0, "", 1e9),
    },
    "adaptation": {
        "alpha": Field("float", 1.0, 0.0, 1e6),
        "beta_ratio": Field("float", 0.1, 0.0, 1e3),
        "switching_rate": Field("float", 0.02, 0.0, 1e3),
        "leakage": Field("float", 0.05, 0.0, 1e3, unit="1/s"),
        "switching_leakage": Field("float", 0.5, 0.0, 1e3, unit="1/s"),
        "switching_width": _pos(0.01, "", 1e3),
        "switching_gain_max": Field("float", 0.02, 0.0, 1.0, unit="rad"),
        "gain_bound": Field("float", 3.0, 0.0, 100.0),
        "freeze_speed": Field("float", 3.0, 0.0, 50.0, unit="m/s"),
        "linear_share_low": Field("float", 0.8, 0.0, 10.0),
        "linear_share_high": Field("float", 0.9, 0.0, 10.0),
        "linear_share_window": Field("float", 2.0, 0.0, 100.0, lo_open=True, unit="s"),
        "linear_share_min_accel": Field("float", 0.5, 0.0, 100.0, unit="m/s²"),
    },
    "lookahead": {
        "time": _pos(0.6, "s", 10.0),
        "minimum": _pos(6.0, "m", 500.0),
        "maximum": _pos(30.0, "m", 500.0),
        "exact": Field("bool", False),
    },
    "baselines": {
        "stanley_gain": _pos(1.0, "", 100.0),
        "stanley_softening": _pos(1.0, "m/s", 100.0),
    },
}

PATCH_KEYS = {"s_start": Field("float", 0.0, 0.0, None, unit="m"),
              "s_end": Field("float", 0.0, 0.0, None, unit="m"),
              "mu": Field("float", 1.0, 0.0, 2.0, lo_open=True),
              "lateral_min": Field("float", -1e9, unit="m"),
              "lateral_max": Field("float", 1e9, unit="m")}


def scenario_dir() -> Path:
    return Path(str(resources.files("sim") / "scenarios"))


def known_scenarios() -> list[str]:
    return sorted(p.stem for p in scenario_dir().glob("*.toml"))


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: ``values`` is the complete nested dict, ``settings`` the same
    typed (what runs are built from), ``source`` the file (or "defaults"), ``base_dir``
    where relative paths in it are resolved, ``overrides`` the ``key=value`` texts applied
    on top of the file, as (key, value) pairs."""

    values: dict
    source: str
    base_dir: Path
    settings: Settings
    overrides: tuple[tuple[str, Any], ...] = ()

    def __getitem__(self, dotted: str) -> Any:
        node: Any = self.values
        for part in dotted.split("."):
            node = node[part]
        return node

    @property
    def name(self) -> str:
        return self.values["name"]

    def overrides_hash(self) -> str | None:
        """8 hex digits naming this set of overrides (None without any): the same values
        give the same digits whatever their order or spelling."""
        if not self.overrides:
            return None
        # the checked values (18 and 18.0 are one speed); a key set twice counts once
        text = repr(sorted((key, repr(self[key])) for key in dict(self.overrides)))
        return hashlib.sha256(text.encode()).hexdigest()[:8]


def resolver(base_dir: Path):
    """How a relative path written in a scenario is found: beside the scenario file when
    it is there, otherwise from the working folder (where a ``--set`` path was typed)."""

    def resolve(path: str) -> Path:
        p = Path(path)
        if p.is_absolute() or not (base_dir / p).exists():
            return p
        return base_dir / p

    return resolve


def _suggest(key: str, options) -> str:
    close = difflib.get_close_matches(key, list(options), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _check_value(source: str, key: str, field: Field, value: Any) -> Any:
    def bad(found: str) -> InputError:
        return InputError(source, f"expected {field.describe()}, found {found}", key)

    kind = field.kind
    if kind == "bool":
        if not isinstance(value, bool):
            raise bad(repr(value))
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise bad(repr(value))
        if field.choices and value not in field.choices:
            raise bad(repr(value) + _suggest(value, field.choices))
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad(repr(value))
        return _check_range(bad, field, value)
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad(repr(value))
        value = float(value)
        if not math.isfinite(value):
            raise bad(repr(value))
        return _check_range(bad, field, value)
    if kind == "floats":
        if not isinstance(value, list) or not value:
            raise bad(repr(value))
        item = Field("float", 0.0, field.lo, field.hi)
        return [_check_value(source, f"{key}[{i}]", item, v) for i, v in enumerate(value)]
    if kind == "options":
        if not isinstance(value, dict):
            raise bad(repr(value))
        return value
    if kind == "patches":
        if not isinstance(value, list):
            raise bad(repr(value))
        out = []
        for i, patch in enumerate(value):
            where = f"{key}[{i}]"
            if not isinstance(patch, dict):
                raise InputError(source, f"expected a table, found {patch!r}", where)
            out.append(_check_table(source, where, PATCH_KEYS, patch, fill=True))
            if not out[-1]["s_end"] > out[-1]["s_start"]:
                raise InputError(source, "s_end must be greater than s_start", f"{where}.s_end")
            if not out[-1]["lateral_max"] > out[-1]["lateral_min"]:
                raise InputError(source, "lateral_max must be greater than lateral_min",
                                 f"{where}.lateral_max")
        return out
    raise AssertionError(kind)  # pragma: no cover


def _check_range(bad, field: Field, value):
    lo_bad = field.lo is not None and (value <= field.lo if field.lo_open else value < field.lo)
    hi_bad = field.hi is not None and (value >= field.hi if field.hi_open else value > field.hi)
    if lo_bad or hi_bad:
        raise bad(repr(value))
    return value


def _check_table(source: str, prefix: str, schema: dict, table: dict, fill: bool) -> dict:
    out: dict = {}
    for key, value in table.items():
        where = f"{prefix}.{key}" if prefix else key
        if key not in schema:
            raise InputError(source, f"unknown key{_suggest(key, schema)}; known here: "
                             f"{', '.join(schema)}", where)
        spec = schema[key]
        if isinstance(spec, dict):
            if not isinstance(value, dict):
                raise InputError(source, f"expected a table [{where}], found {value!r}", where)
            out[key] = _check_table(source, where, spec, value, fill)
        else:
            out[key] = _check_value(source, where, spec, value)
    if fill:
        for key, spec in schema.items():
            if key not in out:
                out[key] = _defaults(spec)
    return out


def _defaults(spec):
    if isinstance(spec, dict):
        return {k: _defaults(v) for k, v in spec.items()}
    return copy.deepcopy(spec.default)


def _cross_checks(source: str, v: dict) -> None:
    dt, period = v["simulation"]["timestep"], v["simulation"]["control_period"]
    if dt > period:
        raise InputError(source, f"timestep {dt:g} s is longer than the control period "
                         f"{period:g} s", "simulation.timestep")
    ratio = period / dt
    if abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise InputError(source, f"timestep {dt:g} s does not divide the control period "
                         f"{period:g} s", "simulation.timestep")
    la = v["lookahead"]
    if la["minimum"] > la["maximum"]:
        raise InputError(source, f"minimum {la['minimum']:g} m exceeds maximum "
                         f"{la['maximum']:g} m", "lookahead.minimum")
    cm = v["controller_model"]
    if cm["actuator_model"] != "none" and cm["actuator_time_constant"] <= 0:
        raise InputError(source, "must be > 0 s for the lag and Padé models (or set "
                         "actuator_model = 'none')", "controller_model.actuator_time_constant")
    weights = v["design"]["state_weights"]
    if len(weights) != 5:
        raise InputError(source, f"expected 5 weights (vy, rz, ηe, Δψ, δa), found "
                         f"{len(weights)}", "design.state_weights")
    ad = v["adaptation"]
    if ad["linear_share_high"] > 0 and ad["linear_share_low"] >= ad["linear_share_high"]:
        raise InputError(source, f"linear_share_low {ad['linear_share_low']:g} must be below "
                         f"linear_share_high {ad['linear_share_high']:g} (or set "
                         "linear_share_high = 0: no weighting)", "adaptation.linear_share_low")
    if v["speed"]["v_start"] > v["speed"]["v_max"]:
        raise InputError(source, "v_start exceeds v_max", "speed.v_start")


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` with a TOML value; a bare word is taken as a string."""
    if "=" not in text:
        raise InputError("--set", f"expected key=value, found {text!r}")
    key, raw = (part.strip() for part in text.split("=", 1))
    if not key:
        raise InputError("--set", f"missing key in {text!r}")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def apply_override(raw: dict, key: str, value: Any) -> None:
    node, schema = raw, SCHEMA
    parts = key.split(".")
    for depth, part in enumerate(parts):
        if not isinstance(schema, dict) or part not in schema:
            options = schema if isinstance(schema, dict) else {}
            if depth < len(parts) - 1:  # a dotted key goes through tables: suggest those
                options = {k: v for k, v in options.items() if isinstance(v, dict)}
            raise InputError("--set", f"unknown key{_suggest(part, options)}; known here: "
                             f"{', '.join(options)}", ".".join(parts[:depth + 1]))
        schema = schema[part]
        if isinstance(schema, Field) and schema.kind == "options" and depth < len(parts) - 1:
            node = node.setdefault(part, {})  # controller_options.<any keyword>
            for inner in parts[depth + 1:-1]:
                node = node.setdefault(inner, {})
            node[parts[-1]] = value
            return
        if depth < len(parts) - 1:
            if not isinstance(schema, dict):
                raise InputError("--set", "is not a table", ".".join(parts[:depth + 1]))
            node = node.setdefault(part, {})
    if isinstance(schema, dict):
        raise InputError("--set", "is a table; set one of its keys: " + ", ".join(schema), key)
    node[parts[-1]] = copy.deepcopy(value)


def normalise_overrides(overrides: Iterable[str] | Mapping[str, Any] | None
                        ) -> list[tuple[str, Any]]:
    """``key=value`` strings (as ``--set`` takes them) or a mapping of keys to values, as
    (key, value) pairs."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        for key in overrides:
            if not isinstance(key, str) or not key:
                raise InputError("overrides", f"keys are dotted scenario keys, found {key!r}")
        return list(overrides.items())
    if isinstance(overrides, str):
        overrides = [overrides]
    return [parse_override(text) if isinstance(text, str) else _not_text(text)
            for text in overrides]


def _not_text(item: Any):
    raise InputError("overrides", f"expected 'key=value' strings, found {item!r}")


def load_scenario(spec: str | None = None,
                  overrides: Iterable[str] | Mapping[str, Any] | None = None) -> Scenario:
    """A scenario by name (shipped) or path; ``overrides`` are ``key=value`` strings or a
    mapping such as ``{"speed.v_max": 18.0}``."""
    spec = spec or "gaydon"
    if spec.endswith(".toml") or "/" in spec:
        path = Path(spec)
    else:
        path = scenario_dir() / f"{spec}.toml"
        if not path.exists():
            raise InputError("scenario", f"unknown scenario {spec!r}"
                             f"{_suggest(spec, known_scenarios())}; known: "
                             f"{', '.join(known_scenarios())}")
    source = str(path)
    text = read_text(path, "no such scenario file")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, f"invalid TOML: {exc}") from None
    pairs = normalise_overrides(overrides)
    overridden = set()
    for key, value in pairs:
        apply_override(raw, key, value)
        overridden.add(key)
    try:
        values = _check_table(source, "", SCHEMA, raw, fill=True)
    except InputError as err:
        where = str(err.location)
        if any(where == key or where.startswith((f"{key}.", f"{key}[")) for key in overridden):
            raise InputError("--set", err.message, err.location) from None  # not the file
        raise
    if "name" not in raw:
        values["name"] = path.stem
    _cross_checks(source, values)
    resolve = resolver(path.parent)
    from .controllers import resolve_spec  # imports a user's module

    blame = "--set" if "controller" in overridden else source
    controller = resolve_spec(values["controller"], resolve, blame)
    return Scenario(values, source, path.parent,
                    build_settings(values, source, resolve, controller), tuple(pairs))

