"""Sweep configs (TOML): what to vary around a base problem config, expanded into points.

A sweep file::

    [sweep]
    name = "roof_height"                 # optional, default: the file name
    base = "wall_roof_jump.toml"         # the problem config, relative to this file
    warm_start = true                    # optional (default true)
    warm_radius = 0.5                    # optional: largest normalised distance to warm-start
    set = { "phases[*].intervals" = 6 }  # optional: fixed overrides for every point

    [[parameters]]                       # a grid: values = [...] or {start, stop, num}
    path = "environment.roof_y"
    values = { start = 0.3, stop = 0.8, num = 11 }

    [[parameters]]                       # seeded random samples
    path = "limits.tau_max"
    values = { distribution = "uniform", low = 8.0, high = 12.0, n = 5, seed = 1 }

    [[variants]]                         # optional: swap whole phase sequences
    name = "wall_kick"
    phases_from = "wall_roof_jump.toml"  # or phases = [{name, contact, duration, intervals}, ..]
    set = { "initial.direction" = [-0.5, 0.866] }   # optional per-variant overrides

Points are the Cartesian product of the grid axes, times the random design (all random axes
share ``n`` and are zipped: sample ``k`` of every random axis together form one random point),
times the variants (outermost).  The resolved config of a point is: base, then the variant's
phases, then ``sweep.set``, then the variant's ``set``, then the point's values.  Every
resolved config is validated with :func:`catjump_opt.config.parse_config` before any solve.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from catjump_opt.config import parse_config
from catjump_opt.errors import ConfigError
from catjump_opt.sweep.paths import parse_path, set_path

DISTRIBUTIONS = ("uniform",)
#: Significant digits kept for generated values (linspace, random): 0.35, not 0.35000000000000003.
GENERATED_DIGITS = 12


@dataclass(frozen=True)
class Axis:
    """One varied config key.

    Attributes
    ----------
    path : str
        Key path into the problem config (see :mod:`catjump_opt.sweep.paths`).
    values : tuple
        The values taken (TOML values: numbers, strings, lists...), in order.
    random : bool
        True for a random-sample axis (zipped with the other random axes).
    """

    path: str
    values: tuple[Any, ...]
    random: bool = False


@dataclass(frozen=True)
class Variant:
    """A named alternative phase sequence (and overrides).

    Attributes
    ----------
    name : str
    phases : tuple of dict or None
        Replacement ``[[phases]]`` (None keeps the base config's).
    overrides : tuple of (path, value)
    """

    name: str
    phases: tuple[Mapping[str, Any], ...] | None = None
    overrides: tuple[tuple[str, Any], ...] = ()


@dataclass(frozen=True)
class Point:
    """One solve of the sweep.

    Attributes
    ----------
    index : int
        Position in the expansion order.
    variant : str
        Variant name (``''`` when the sweep has no variants).
    values : tuple of (path, value)
        The varied values, in axis order.
    config : dict
        The resolved problem config mapping (as TOML would give it).
    key : str
        Stable hash of ``config`` (see :func:`config_key`): identifies the point across runs.
    """

    index: int
    variant: str
    values: tuple[tuple[str, Any], ...]
    config: Mapping[str, Any] = field(repr=False)
    key: str = ""


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep.

    Attributes
    ----------
    name : str
    source : Path or None
        The sweep file.
    base : dict
        The base problem config mapping.
    axes : tuple of Axis
    variants : tuple of Variant
        Empty when the sweep has none (every point then has variant ``''``).
    overrides : tuple of (path, value)
        ``sweep.set``.
    warm_start : bool
    warm_radius : float
        Largest normalised distance [-] of a warm-start source (``inf``: any).
    points : tuple of Point
    """

    name: str
    source: Path | None
    base: Mapping[str, Any] = field(repr=False)
    axes: tuple[Axis, ...]
    variants: tuple[Variant, ...]
    overrides: tuple[tuple[str, Any], ...]
    warm_start: bool
    warm_radius: float
    points: tuple[Point, ...] = field(repr=False)

    @property
    def paths(self) -> tuple[str, ...]:
        return tuple(a.path for a in self.axes)


def config_key(config: Mapping[str, Any]) -> str:
    """Stable hash (16 hex digits of SHA-256) of a resolved config mapping.

    Independent of key order; floats enter through their shortest ``repr``, so the same TOML
    values always give the same key, on any machine and Python run.
    """
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _round(v: float) -> float:
    return float(f"{v:.{GENERATED_DIGITS}g}")


def _finite(v: Any, path: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(path, f"expected a finite number, got {v!r}")
    return float(v)


def _check_keys(table: Mapping[str, Any], allowed: set[str], path: str) -> None:
    for k in table:
        if k not in allowed:
            raise ConfigError(f"{path}.{k}", f"unknown key; allowed: {', '.join(sorted(allowed))}")


def _read_toml(path: Path, where: str) -> dict[str, Any]:
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(where, f"cannot read {path}: {e.strerror}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(where, f"{path} is not valid TOML: {e}") from None


def _axis(entry: Any, i: int) -> Axis:
    where = f"parameters[{i}]"
    if not isinstance(entry, dict):
        raise ConfigError(where, "expected a table {path = .., values = ..}")
    _check_keys(entry, {"path", "values"}, where)
    if "path" not in entry:
        raise ConfigError(f"{where}.path", "missing (a config key path like 'environment.roof_y')")
    path = entry["path"]
    parse_path(path, f"{where}.path")
    if "values" not in entry:
        raise ConfigError(f"{where}.values", "missing: a list, {start, stop, num} or "
                                             "{distribution, low, high, n, seed}")
    v = entry["values"]
    w = f"{where}.values"
    if isinstance(v, list):
        if not v:
            raise ConfigError(w, "empty list")
        return Axis(path, tuple(v))
    if not isinstance(v, dict):
        raise ConfigError(w, f"expected a list or a table, got {v!r}")
    if "distribution" in v:
        _check_keys(v, {"distribution", "low", "high", "n", "seed"}, w)
        if v["distribution"] not in DISTRIBUTIONS:
            raise ConfigError(f"{w}.distribution",
                              f"expected one of {DISTRIBUTIONS}, got {v['distribution']!r}")
        for k in ("low", "high", "n", "seed"):
            if k not in v:
                raise ConfigError(f"{w}.{k}", "missing")
        low, high = _finite(v["low"], f"{w}.low"), _finite(v["high"], f"{w}.high")
        if high <= low:
            raise ConfigError(f"{w}.high", f"must exceed low ({low}), got {high}")
        n, seed = v["n"], v["seed"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(f"{w}.n", f"expected an integer >= 1, got {n!r}")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"{w}.seed", f"expected an integer >= 0, got {seed!r}")
        samples = np.random.default_rng(seed).uniform(low, high, n)
        return Axis(path, tuple(_round(float(s)) for s in samples), random=True)
    _check_keys(v, {"start", "stop", "num"}, w)
    for k in ("start", "stop", "num"):
        if k not in v:
            raise ConfigError(f"{w}.{k}", "missing")
    start, stop = _finite(v["start"], f"{w}.start"), _finite(v["stop"], f"{w}.stop")
    num = v["num"]
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise ConfigError(f"{w}.num", f"expected an integer >= 1, got {num!r}")
    return Axis(path, tuple(_round(float(s)) for s in np.linspace(start, stop, num)))


def _overrides(table: Any, where: str) -> tuple[tuple[str, Any], ...]:
    if not isinstance(table, dict):
        raise ConfigError(where, "expected a table of key path = value")
    out = []
    for k, val in table.items():
        parse_path(k, f"{where}.{k}")
        out.append((k, val))
    return tuple(out)


def _variant(entry: Any, i: int, folder: Path) -> Variant:
    where = f"variants[{i}]"
    if not isinstance(entry, dict):
        raise ConfigError(where, "expected a table {name, phases_from | phases, set}")
    _check_keys(entry, {"name", "phases_from", "phases", "set"}, where)
    name = entry.get("name")
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "_-" for c in name):
        raise ConfigError(f"{where}.name", f"expected a name of letters, digits, '_' or '-', "
                                           f"got {name!r}")
    if "phases_from" in entry and "phases" in entry:
        raise ConfigError(f"{where}.phases", "give either phases or phases_from, not both")
    phases = None
    if "phases_from" in entry:
        src = entry["phases_from"]
        if not isinstance(src, str):
            raise ConfigError(f"{where}.phases_from", f"expected a file path, got {src!r}")
        other = _read_toml(folder / src, f"{where}.phases_from")
        if not isinstance(other.get("phases"), list):
            raise ConfigError(f"{where}.phases_from", f"{src} has no [[phases]]")
        phases = tuple(other["phases"])
    elif "phases" in entry:
        if not isinstance(entry["phases"], list) or not entry["phases"]:
            raise ConfigError(f"{where}.phases", "expected an array of phase tables")
        phases = tuple(entry["phases"])
    overrides = _overrides(entry.get("set", {}), f"{where}.set")
    return Variant(name=name, phases=phases, overrides=overrides)


def resolve(base: Mapping[str, Any], variant: Variant | None,
            overrides: tuple[tuple[str, Any], ...], values: tuple[tuple[str, Any], ...]
            ) -> dict[str, Any]:
    """The resolved problem config of one point (see the module docstring for the order)."""
    cfg: dict[str, Any] = copy.deepcopy(dict(base))
    if variant is not None and variant.phases is not None:
        cfg["phases"] = [dict(p) for p in variant.phases]
    for path, val in overrides + (variant.overrides if variant is not None else ()) + values:
        cfg = set_path(cfg, path, val)
    return cfg


def _expand(base, axes, variants, overrides) -> tuple[Point, ...]:
    grid = [a for a in axes if not a.random]
    rand = [a for a in axes if a.random]
    grid_combos = list(itertools.product(*[range(len(a.values)) for a in grid]))
    n_rand = len(rand[0].values) if rand else 1
    points = []
    for var in (variants or (None,)):
        for combo in grid_combos:
            for k in range(n_rand):
                chosen = {a.path: a.values[j] for a, j in zip(grid, combo, strict=True)}
                chosen.update({a.path: a.values[k] for a in rand})
                values = tuple((a.path, chosen[a.path]) for a in axes)
                cfg = resolve(base, var, overrides, values)
                points.append(Point(index=len(points), variant=var.name if var else "",
                                    values=values, config=cfg, key=config_key(cfg)))
    return tuple(points)


def _validate_point(p: Point) -> None:
    try:
        parse_config(p.config)
    except ConfigError as e:
        desc = ", ".join(f"{k} = {v!r}" for k, v in p.values)
        var = f"variant {p.variant!r}, " if p.variant else ""
        raise ConfigError(e.path, f"{e.message} (sweep point {var}{desc})") from None


def parse_sweep(table: Mapping[str, Any], folder: str | Path = ".", name: str = "sweep",
                source: Path | None = None) -> SweepSpec:
    """Validate a sweep mapping (as read from TOML) and expand its points.

    Parameters
    ----------
    table : mapping
        The sweep file's content.
    folder : path
        Folder that ``sweep.base`` and ``variants[*].phases_from`` are relative to.
    name : str
        Default name.

    Raises
    ------
    ConfigError
        With the key path of the offending entry: in the sweep file (``sweep.base``,
        ``parameters[1].values.num``, ``variants[0].phases_from``...) or in the resolved problem
        config of a point (``environment.roof_y``, ``phases[2].duration.max``...).
    """
    folder = Path(folder)
    if not isinstance(table, Mapping):
        raise ConfigError("", "sweep config must be a table")
    for k in table:
        if k not in ("sweep", "parameters", "variants"):
            raise ConfigError(k, "unknown key; allowed: parameters, sweep, variants")
    head = table.get("sweep")
    if not isinstance(head, dict):
        raise ConfigError("sweep", "missing [sweep] table (with base = \"problem.toml\")")
    _check_keys(head, {"name", "base", "warm_start", "warm_radius", "set", "description"},
                "sweep")
    if "base" not in head or not isinstance(head["base"], str):
        raise ConfigError("sweep.base", "missing: path of the base problem config (relative to "
                                        "the sweep file)")
    base = _read_toml(folder / head["base"], "sweep.base")
    warm = head.get("warm_start", True)
    if not isinstance(warm, bool):
        raise ConfigError("sweep.warm_start", f"expected true or false, got {warm!r}")
    radius = head.get("warm_radius", math.inf)
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not radius > 0:
        raise ConfigError("sweep.warm_radius", f"expected a number > 0, got {radius!r}")
    overrides = _overrides(head.get("set", {}), "sweep.set")

    raw_axes = table.get("parameters", [])
    if not isinstance(raw_axes, list):
        raise ConfigError("parameters", "expected an array of tables [[parameters]]")
    axes = tuple(_axis(e, i) for i, e in enumerate(raw_axes))
    seen: dict[str, int] = {}
    for i, a in enumerate(axes):
        if a.path in seen:
            raise ConfigError(f"parameters[{i}].path",
                              f"{a.path!r} is already varied by parameters[{seen[a.path]}]")
        seen[a.path] = i
    rand = [(i, a) for i, a in enumerate(axes) if a.random]
    for i, a in rand[1:]:
        if len(a.values) != len(rand[0][1].values):
            raise ConfigError(f"parameters[{i}].values.n",
                              f"random axes are sampled jointly and need the same n: "
                              f"{len(a.values)} != {len(rand[0][1].values)} "
                              f"(parameters[{rand[0][0]}])")
    raw_vars = table.get("variants", [])
    if not isinstance(raw_vars, list):
        raise ConfigError("variants", "expected an array of tables [[variants]]")
    variants = tuple(_variant(e, i, folder) for i, e in enumerate(raw_vars))
    names = [v.name for v in variants]
    for i, n in enumerate(names):
        if names.index(n) != i:
            raise ConfigError(f"variants[{i}].name", f"duplicate variant name {n!r}")
    if not axes and not variants:
        raise ConfigError("parameters", "nothing to vary: give [[parameters]] or [[variants]]")

    points = _expand(base, axes, variants, overrides)
    keys: dict[str, Point] = {}
    for p in points:
        _validate_point(p)
        if p.key in keys:
            raise ConfigError("parameters", f"points {keys[p.key].index} and {p.index} resolve "
                                            "to the same problem config (repeated values?)")
        keys[p.key] = p
    sweep_name = head.get("name", name)
    if not isinstance(sweep_name, str):
        raise ConfigError("sweep.name", f"expected a string, got {sweep_name!r}")
    return SweepSpec(name=sweep_name, source=source, base=base, axes=axes, variants=variants,
                     overrides=overrides, warm_start=warm, warm_radius=float(radius),
                     points=points)


def load_sweep(path: str | Path) -> SweepSpec:
    """Read, validate and expand a sweep TOML file (paths inside are relative to it)."""
    path = Path(path)
    table = _read_toml(path, str(path))
    return parse_sweep(table, folder=path.parent, name=path.stem, source=path.resolve())
