"""Scenarios: TOML files, validated against one schema before anything is compiled.

The schema is derived from the typed settings (``sim.experiment.settings``): every key has
a type, a range and a default declared once, beside the object that owns it. Unknown keys
get a "did you mean" suggestion; cross-field rules are the owners' own and are checked
when the settings are built. Errors are ``InputError``s naming the file and the key;
``--set key=value`` overrides go through the same checks. A file may start from another
(``base = "gaydon"``, a shipped name or a path) and say only what it changes; renamed keys
of older files load with one warning line each.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import tomllib
import types
import typing
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from tracks import InputError, InputWarning
from tracks.errors import read_text, suggest

from .settings import RENAMED, Settings, settings_fields

# Keys of a scenario file that are not settings: what the file starts from.
FILE_KEYS = ("base",)


@dataclass(frozen=True)
class Field:
    """One scenario value: its ``kind`` ("float", "int", "bool", "str", "floats", "path",
    "tables": a list of tables of ``item``'s keys, "options": a free table of keyword
    arguments), default (as TOML writes it), range, the allowed choices of a string, its
    unit and one-line meaning; ``path`` is "file" or "track" for values that name files."""

    kind: str
    default: Any
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple[str, ...] | None = None
    unit: str = ""
    doc: str = ""
    path: str = ""
    item: dict | None = None  # the schema of each table of a "tables" field

    def describe(self) -> str:
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        what = {"float": "a number", "int": "an integer", "bool": "true or false",
                "str": "a string", "floats": "a list of numbers",
                "path": "a string naming a file ('': none)", "tables": "a list of tables",
                "options": "a table"}[self.kind]
        if self.lo is not None or self.hi is not None:
            # Integers in full (a seed's bound is no use as 4.29497e+09), numbers short.
            num = (lambda x: f"{int(x)}") if self.kind == "int" else (lambda x: f"{x:g}")
            lo = "" if self.lo is None else f"{'(' if self.lo_open else '['}{num(self.lo)}"
            hi = "" if self.hi is None else f"{num(self.hi)}{')' if self.hi_open else ']'}"
            if self.lo is not None and self.hi is not None:
                what += f" in {lo}, {hi}"
            elif self.lo is not None:
                what += f" {'>' if self.lo_open else '≥'} {num(self.lo)}"
            else:
                what += f" {'<' if self.hi_open else '≤'} {num(self.hi)}"
        return what + (f" {self.unit}" if self.unit else "")


def _interval(text: str) -> dict:
    """``"(0, 80]"`` → lo 0 (open), hi 80; an empty end is unbounded."""
    lo, hi = (part.strip() for part in text[1:-1].split(","))
    return {"lo": float(lo) if lo else None, "hi": float(hi) if hi else None,
            "lo_open": text[0] == "(", "hi_open": text[-1] == ")"}


def _toml_form(value: Any) -> Any:
    """A default as a scenario file writes it."""
    if value is None:
        return ""
    if isinstance(value, tuple):
        return [_toml_form(v) for v in value]
    if dataclasses.is_dataclass(value):
        return {f.name: _toml_form(getattr(value, f.name)) for f in settings_fields(type(value))}
    if isinstance(value, Path):
        return str(value)
    return copy.deepcopy(value)


def _kind(hint: Any) -> tuple[str, type | None]:
    """The schema kind of a field's type, and the dataclass of a list of tables."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint in (bool, int, float, str):
        return hint.__name__, None
    if origin is dict:
        return "options", None
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        if args[0] is float:
            return "floats", None
        if dataclasses.is_dataclass(args[0]):
            return "tables", args[0]
    if origin in (typing.Union, types.UnionType) and Path in args:
        return "path", None
    raise TypeError(f"no scenario kind for {hint!r}")


def schema_of(cls: type) -> dict[str, Any]:
    """The TOML schema of a settings class: a ``Field`` per key, a dict per table."""
    hints = typing.get_type_hints(cls)
    out: dict[str, Any] = {}
    for f in settings_fields(cls):
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if dataclasses.is_dataclass(default) and "doc" not in f.metadata:
            out[f.name] = schema_of(type(default))
            continue
        kind, item = _kind(hints[f.name])
        meta = f.metadata
        out[f.name] = Field(
            kind, _toml_form(default), choices=meta.get("choices"), unit=meta.get("unit", ""),
            doc=meta["doc"], path=meta.get("path", ""),
            item=schema_of(item) if item is not None else None,
            **(_interval(meta["range"]) if "range" in meta else {}))
    return out


SCHEMA: dict[str, Any] = schema_of(Settings)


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
    return suggest(key, options)


def _check_value(source: str, key: str, field: Field, value: Any) -> Any:
    def bad(found: str) -> InputError:
        return InputError(source, f"expected {field.describe()}, found {found}", key)

    kind = field.kind
    if kind == "bool":
        if not isinstance(value, bool):
            raise bad(repr(value))
        return value
    if kind in ("str", "path"):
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
    if kind == "tables":
        if not isinstance(value, list):
            raise bad(repr(value))
        out = []
        for i, table in enumerate(value):
            where = f"{key}[{i}]"
            if not isinstance(table, dict):
                raise InputError(source, f"expected a table, found {table!r}", where)
            out.append(_check_table(source, where, field.item, table, fill=True))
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


def canonical_key(key: str, source: str = "--set") -> str:
    """A dotted key with a renamed table's old name replaced, saying so in one line."""
    table, dot, rest = key.partition(".")
    if table not in RENAMED:
        return key
    new = RENAMED[table] + dot + rest
    warnings.warn(InputWarning(f"{source}: {key} is now {new}; the old name still loads"),
                  stacklevel=3)
    return new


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




def _rename_tables(raw: dict, source: str) -> dict:
    """Today's names for a file's renamed tables, one warning line for each."""
    for old, new in RENAMED.items():
        if old in raw:
            if new in raw:
                raise InputError(source, f"[{old}] is the old name of [{new}]: give one", old)
            warnings.warn(InputWarning(f"{source}: [{old}] is now [{new}]; the old name "
                                       "still loads"), stacklevel=4)
            raw = {(new if k == old else k): v for k, v in raw.items()}
    return raw


def _parse(path: Path) -> dict:
    text = read_text(path, "no such scenario file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, f"invalid TOML: {exc}") from None


def scenario_path(spec: str, base_dir: Path | None = None) -> Path:
    """A shipped scenario's file by name, or a file by path (relative ones from
    ``base_dir`` when given, the folder of the file that names it)."""
    if spec.endswith(".toml") or "/" in spec:
        path = Path(spec)
        return base_dir / path if base_dir is not None and not path.is_absolute() else path
    path = scenario_dir() / f"{spec}.toml"
    if not path.exists():
        raise InputError("scenario", f"unknown scenario {spec!r}"
                         f"{_suggest(spec, known_scenarios())}; known: "
                         f"{', '.join(known_scenarios())}")
    return path


def _merge(base: dict, changes: dict, schema: dict) -> dict:
    """``changes`` on top of ``base``: tables merge key by key, values replace."""
    out = copy.deepcopy(base)
    for key, value in changes.items():
        spec = schema.get(key)
        if isinstance(spec, dict) and isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value, spec)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _absolute_paths(raw: dict, schema: dict, resolve) -> None:
    """Paths a base file wrote, made to work from the file that derives from it."""
    for key, value in raw.items():
        spec = schema.get(key)
        if isinstance(spec, dict) and isinstance(value, dict):
            _absolute_paths(value, spec, resolve)
        elif isinstance(spec, Field) and spec.path and isinstance(value, str) and value:
            raw[key] = resolve_path(value, spec.path, resolve)


def resolve_path(text: str, how: str, resolve) -> str:
    """A ``path`` value with its file part resolved: "file" a plain path, "track" a
    shipped track's name or a CSV / OpenDRIVE file (``FILE.xodr#ID,ID``)."""
    if how == "track":
        file, hash_, chain = text.partition("#")
        return str(resolve(file)) + hash_ + chain if file.endswith((".csv", ".xodr")) \
            else text
    return str(resolve(text))


def read_raw(path: Path, chain: tuple[Path, ...] = ()) -> dict:
    """A scenario file's own keys on top of its base's (recursively), with renamed tables
    under today's names; ``name`` and ``description`` are the file's own."""
    source = str(path)
    raw = _parse(path)
    if not isinstance(raw.get("base", ""), str):
        raise InputError(source, f"expected a scenario name or path, found "
                         f"{raw['base']!r}", "base")
    base = raw.pop("base", None)
    raw = _rename_tables(raw, source)
    if base is None:
        return raw
    base_path = scenario_path(base, path.parent)
    if base_path.resolve() in chain or base_path.resolve() == path.resolve():
        raise InputError(source, f"base {base!r} leads back to this file", "base")
    parent = read_raw(base_path, (*chain, path.resolve()))
    parent.pop("name", None)
    parent.pop("description", None)
    _absolute_paths(parent, SCHEMA, resolver(base_path.parent))
    _check_table(str(base_path), "", SCHEMA, parent, fill=False)  # named as the base
    return _merge(parent, raw, SCHEMA)


def build(cls: type, values: dict, source: str, resolve, prefix: str = "") -> Any:
    """The typed settings of a checked table: paths resolved, lists as tuples, tables as
    their classes. A rule the class refuses is an ``InputError`` at the key its message
    starts with."""
    kwargs: dict[str, Any] = {}
    schema = schema_of(cls)
    for f in settings_fields(cls):
        spec, value = schema[f.name], values[f.name]
        where = f"{prefix}.{f.name}" if prefix else f.name
        default = f.default if f.default is not dataclasses.MISSING else None
        if isinstance(spec, dict):
            kwargs[f.name] = build(type(default), value, source, resolve, where)
        elif spec.kind == "floats":
            kwargs[f.name] = tuple(value)
        elif spec.kind == "tables":
            item = typing.get_args(typing.get_type_hints(cls)[f.name])[0]
            kwargs[f.name] = tuple(build(item, table, source, resolve, f"{where}[{i}]")
                                   for i, table in enumerate(value))
        elif spec.kind == "path":
            kwargs[f.name] = Path(resolve_path(value, spec.path, resolve)) if value else None
        elif spec.path:
            kwargs[f.name] = resolve_path(value, spec.path, resolve)
        else:
            kwargs[f.name] = copy.deepcopy(value)
    try:
        return cls(**kwargs)
    except ValueError as exc:
        message = str(exc)
        first = message.split(" ", 1)[0].rstrip(":")
        key = f"{prefix}.{first}" if prefix else first
        raise InputError(source, message, key if first in schema else prefix or None) \
            from None


def load_scenario(spec: str | None = None,
                  overrides: Iterable[str] | Mapping[str, Any] | None = None) -> Scenario:
    """A scenario by name (shipped) or path; ``overrides`` are ``key=value`` strings or a
    mapping such as ``{"speed.v_max": 18.0}``."""
    path = scenario_path(spec or "gaydon")
    source = str(path)
    raw = read_raw(path)
    # The file's own relative paths, found beside it (as its bases' are): the values then
    # say which file, so the resolved text (``--show``) loads back to the same values.
    _absolute_paths(raw, SCHEMA, resolver(path.parent))
    pairs = [(canonical_key(key), value) for key, value in normalise_overrides(overrides)]
    overridden = set()
    for key, value in pairs:
        apply_override(raw, key, value)
        overridden.add(key)
    resolve = resolver(path.parent)
    try:
        values = _check_table(source, "", SCHEMA, raw, fill=True)
        if "name" not in raw:
            values["name"] = path.stem
        settings = build(Settings, values, source, resolve)
    except InputError as err:
        where = str(err.location)
        if any(where == key or where.startswith((f"{key}.", f"{key}[")) for key in overridden):
            raise InputError("--set", err.message, err.location) from None  # not the file
        raise
    from .controllers import resolve_spec  # imports a user's module
    from .estimation import check_sensor_timing, resolve_estimator

    blame = "--set" if "controller" in overridden else source
    controller = resolve_spec(values["controller"], resolve, blame)
    blame = "--set" if "estimator.mode" in overridden else source
    estimator = resolve_estimator(settings.estimator.mode, resolve, blame)
    check_sensor_timing(settings, source, overridden)
    settings = dataclasses.replace(
        settings, controller=controller,
        estimator=dataclasses.replace(settings.estimator, mode=estimator))
    return Scenario(values, source, path.parent, settings, tuple(pairs))
