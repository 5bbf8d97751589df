"""Robot and environment parameters (paper Table 2), as immutable dataclasses.

Units: masses in kg, lengths in m, inertias in kg·m², viscous friction in N·m·s/rad,
gravity in m/s².

Conventions (paper Fig. 3): the robot is split at the middle of its body into two 4-link
chains, the fore chain ``F`` and the rear (hind) chain ``R``.  Each chain's base is its toe;
link 1 is the lowest leg link (toe to ankle), link 4 is half of the body and ends at the
body junction (the middle of the body).  Link ``i`` has length ``l[i]``, its centre of
mass lies at ``a[i]`` from its toe-side joint, its inertia about that centre is ``J[i]``.
``V[i]`` is the viscous friction coefficient of joint ``i`` (joint 1 is the toe pivot).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from catjump_opt.errors import ConfigError

TABLE2_M = (0.15, 0.15, 0.195, 0.32)
TABLE2_L = (0.09, 0.12, 0.09, 0.15)
TABLE2_A = (0.045, 0.06, 0.045, 0.075)
TABLE2_V = (0.02, 0.34, 0.34, 0.34)
G_DEFAULT = 9.81


def _vec4(value: Any, path: str) -> tuple[float, float, float, float]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (float(value),) * 4
    if not isinstance(value, (list, tuple)) or len(value) != 4:
        raise ConfigError(path, f"expected a list of 4 numbers (links 1..4), got {value!r}")
    out = []
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{path}[{i}]", f"expected a number, got {v!r}")
        out.append(float(v))
    return tuple(out)  # type: ignore[return-value]


@dataclass(frozen=True)
class ChainParams:
    """Parameters of one 4-link chain (links 1..4 from the toe to the body junction).

    Attributes
    ----------
    m : tuple of 4 float
        Link masses [kg].
    l : tuple of 4 float
        Link lengths [m]; ``l[3]`` is half the body length.
    a : tuple of 4 float
        Distance of each link's centre of mass from its toe-side joint [m], in [0, l].
    J : tuple of 4 float or None
        Link inertias about their centres of mass [kg·m²]; ``None`` gives the slender-rod
        value ``m l² / 12`` of Table 2.
    V : tuple of 4 float
        Viscous joint friction [N·m·s/rad]; ``V[0]`` acts at the toe pivot and only while
        that toe is in contact.
    """

    m: tuple[float, float, float, float] = TABLE2_M
    l: tuple[float, float, float, float] = TABLE2_L
    a: tuple[float, float, float, float] = TABLE2_A
    J: tuple[float, float, float, float] | None = None
    V: tuple[float, float, float, float] = TABLE2_V

    def __post_init__(self) -> None:
        for name in ("m", "l", "a", "V"):
            object.__setattr__(self, name, _vec4(getattr(self, name), name))
        if self.J is None:
            object.__setattr__(
                self, "J", tuple(mi * li**2 / 12.0 for mi, li in zip(self.m, self.l, strict=True))
            )
        else:
            object.__setattr__(self, "J", _vec4(self.J, "J"))
        self.validate()

    def validate(self, prefix: str = "robot") -> None:
        """Refuse non-physical values; the error names the key, e.g. ``robot.m[2]``."""
        for i in range(4):
            if not math.isfinite(self.m[i]) or self.m[i] <= 0:
                raise ConfigError(f"{prefix}.m[{i}]", f"mass must be > 0 kg, got {self.m[i]}")
            if not math.isfinite(self.l[i]) or self.l[i] <= 0:
                raise ConfigError(f"{prefix}.l[{i}]", f"length must be > 0 m, got {self.l[i]}")
            if not math.isfinite(self.J[i]) or self.J[i] <= 0:  # type: ignore[index]
                raise ConfigError(
                    f"{prefix}.J[{i}]", f"inertia must be > 0 kg·m², got {self.J[i]}"  # type: ignore[index]
                )
            if not (0.0 <= self.a[i] <= self.l[i]):
                raise ConfigError(
                    f"{prefix}.a[{i}]",
                    f"centre-of-mass offset must lie in [0, l[{i}]] = [0, {self.l[i]}] m, "
                    f"got {self.a[i]}",
                )
            if not math.isfinite(self.V[i]) or self.V[i] < 0:
                raise ConfigError(f"{prefix}.V[{i}]", f"friction must be >= 0, got {self.V[i]}")

    @property
    def mass(self) -> float:
        """Total mass of the chain [kg]."""
        return float(sum(self.m))


@dataclass(frozen=True)
class RobotParams:
    """Parameters of the whole robot: the fore chain, the rear chain and gravity.

    The defaults are the paper's Table 2 for both chains, ``g = 9.81`` m/s²; the total
    mass is 1.63 kg.
    """

    fore: ChainParams = field(default_factory=ChainParams)
    rear: ChainParams = field(default_factory=ChainParams)
    g: float = G_DEFAULT

    def __post_init__(self) -> None:
        if not math.isfinite(self.g) or self.g < 0:
            raise ConfigError("robot.g", f"gravity must be >= 0 m/s², got {self.g}")

    @property
    def mass(self) -> float:
        """Total mass [kg]."""
        return self.fore.mass + self.rear.mass

    def chain(self, name: str) -> ChainParams:
        """The chain called ``'F'`` (fore) or ``'R'`` (rear)."""
        if name == "F":
            return self.fore
        if name == "R":
            return self.rear
        raise ValueError(f"unknown chain {name!r}; expected 'F' or 'R'")

    def scaled(self, mass_scale: float = 1.0, length_scale: float = 1.0) -> RobotParams:
        """A copy with every mass and length multiplied (for model-mismatch studies)."""

        def sc(c: ChainParams) -> ChainParams:
            m = tuple(x * mass_scale for x in c.m)
            l_ = tuple(x * length_scale for x in c.l)
            a = tuple(x * length_scale for x in c.a)
            J = tuple(x * mass_scale * length_scale**2 for x in c.J)  # type: ignore[union-attr]
            return replace(c, m=m, l=l_, a=a, J=J)

        return replace(self, fore=sc(self.fore), rear=sc(self.rear))

    def to_dict(self) -> dict[str, Any]:
        """Plain-data view (lists of four per chain), as written into ``solution.json``."""
        out: dict[str, Any] = {"g": self.g}
        for key in ("m", "l", "a", "J", "V"):
            f, r = list(getattr(self.fore, key)), list(getattr(self.rear, key))
            out[key] = f if f == r else {"fore": f, "rear": r}
        return out


SURFACES = ("floor", "wall", "roof")


@dataclass(frozen=True)
class Environment:
    """The floor, the wall and the roof (paper section 4).

    The wall-and-roof block occupies ``x <= wall_x, y <= roof_y``: its right face is the wall
    (a vertical surface at ``x = wall_x`` [m]), its top is the roof (``y = roof_y`` [m]).  The
    floor is ``y = floor_y`` [m].  ``mu`` holds the Coulomb friction coefficient per surface.
    """

    floor_y: float = 0.0
    wall_x: float = -0.4
    roof_y: float = 0.5
    mu_floor: float = 1.0
    mu_wall: float = 1.0
    mu_roof: float = 1.0

    def __post_init__(self) -> None:
        for name in ("floor_y", "wall_x", "roof_y", "mu_floor", "mu_wall", "mu_roof"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"environment.{name}", f"expected a finite number, got {v!r}")
        for s in SURFACES:
            if getattr(self, f"mu_{s}") < 0:
                raise ConfigError(f"environment.mu.{s}", "friction coefficient must be >= 0")
        if self.roof_y <= self.floor_y:
            raise ConfigError("environment.roof_y", "roof must be above the floor")

    def mu(self, surface: str) -> float:
        """Friction coefficient of ``surface`` ('floor', 'wall' or 'roof')."""
        if surface not in SURFACES:
            raise ValueError(f"unknown surface {surface!r}; expected one of {SURFACES}")
        return float(getattr(self, f"mu_{surface}"))

    def to_dict(self) -> dict[str, Any]:
        return {
            "wall_x": self.wall_x,
            "roof_y": self.roof_y,
            "floor_y": self.floor_y,
            "mu": {s: self.mu(s) for s in SURFACES},
        }


_CHAIN_KEYS = {"m", "l", "a", "J", "V"}


def _check_keys(table: Mapping[str, Any], allowed: set[str], prefix: str) -> None:
    for key in table:
        if key not in allowed:
            raise ConfigError(
                f"{prefix}.{key}", f"unknown key; allowed keys are {sorted(allowed)}"
            )


def robot_from_table(table: Mapping[str, Any] | None, prefix: str = "robot") -> RobotParams:
    """Build :class:`RobotParams` from a ``[robot]`` TOML table.

    Keys ``m, l, a, J, V`` (lists of four, or one number for all links) and ``g`` apply to
    both chains; sub-tables ``[robot.fore]`` and ``[robot.rear]`` override them per chain.
    Unknown keys and non-physical values raise :class:`ConfigError` naming the key.
    """
    table = dict(table or {})
    if not isinstance(table, dict):
        raise ConfigError(prefix, "expected a table")
    _check_keys(table, _CHAIN_KEYS | {"g", "fore", "rear"}, prefix)
    common = {k: _vec4(table[k], f"{prefix}.{k}") for k in _CHAIN_KEYS if k in table}
    chains = {}
    for name in ("fore", "rear"):
        sub = table.get(name, {})
        if not isinstance(sub, dict):
            raise ConfigError(f"{prefix}.{name}", "expected a table")
        _check_keys(sub, _CHAIN_KEYS, f"{prefix}.{name}")
        kw = dict(common)
        kw.update({k: _vec4(sub[k], f"{prefix}.{name}.{k}") for k in sub})
        where = f"{prefix}.{name}" if sub else prefix
        try:
            chains[name] = ChainParams(**kw)
        except ConfigError as e:  # re-home the path onto the config key
            raise ConfigError(e.path.replace("robot", where, 1), e.message) from None
    g = table.get("g", G_DEFAULT)
    if isinstance(g, bool) or not isinstance(g, (int, float)):
        raise ConfigError(f"{prefix}.g", f"expected a number, got {g!r}")
    return RobotParams(fore=chains["fore"], rear=chains["rear"], g=float(g))


def environment_from_table(
    table: Mapping[str, Any] | None, prefix: str = "environment"
) -> Environment:
    """Build :class:`Environment` from an ``[environment]`` TOML table.

    Keys: ``floor_y``, ``wall_x``, ``roof_y`` [m] and ``mu`` (one number for every surface, or
    a table ``{floor = .., wall = .., roof = ..}``).
    """
    table = dict(table or {})
    _check_keys(table, {"floor_y", "wall_x", "roof_y", "mu"}, prefix)
    kw: dict[str, float] = {}
    for k in ("floor_y", "wall_x", "roof_y"):
        if k in table:
            v = table[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"{prefix}.{k}", f"expected a number in m, got {v!r}")
            kw[k] = float(v)
    mu = table.get("mu")
    if mu is not None:
        if isinstance(mu, dict):
            _check_keys(mu, set(SURFACES), f"{prefix}.mu")
            items = mu.items()
        else:
            items = [(s, mu) for s in SURFACES]
        for s, v in items:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0:
                raise ConfigError(f"{prefix}.mu.{s}" if isinstance(mu, dict) else f"{prefix}.mu",
                                  f"friction coefficient must be a number >= 0, got {v!r}")
            kw[f"mu_{s}"] = float(v)
    try:
        return Environment(**kw)
    except ConfigError as e:
        raise ConfigError(e.path, e.message) from None
