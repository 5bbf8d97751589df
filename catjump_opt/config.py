"""Problem configs (TOML): loading and validation with key-path error messages.

A config has the tables ``[problem]``, ``[robot]`` (see
:func:`catjump_opt.params.robot_from_table`), ``[environment]``, ``[limits]``, ``[initial]``,
``[solver]`` and an array of tables ``[[phases]]``.  Every key, its type, default and unit is
listed in the README ("Config reference"); :class:`ProblemConfig` holds the defaults.

Errors are :class:`~catjump_opt.errors.ConfigError` whose ``path`` names the offending key, e.g.
``phases[2].duration.max`` or ``limits.tau_max``.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from catjump_opt.errors import ConfigError
from catjump_opt.params import (
    SURFACES,
    Environment,
    RobotParams,
    environment_from_table,
    robot_from_table,
)

#: Default joint limits [rad] for joints 2-4 of each chain: they keep the knees from inverting
#: (the zig-zag leg of the model transformation: rear th2 > 0 > th3, the fore leg mirrored) and
#: keep every joint away from full folding.
DEFAULT_JOINT_LIMITS = {
    "F": ((-2.9, 0.1, -3.0), (-0.1, 2.9, 0.5)),
    "R": ((0.1, -2.9, -0.5), (2.9, -0.1, 3.0)),
}
#: A crouch used when no posture is selected: joints ``[th_F2, th_F3, th_F4, th_R2, th_R3,
#: th_R4]`` [rad] (the fore leg mirrors the rear one), level body.
DEFAULT_CROUCH = (-1.9, 2.0, -2.4, 1.9, -2.0, 2.4)

OBJECTIVES = ("effort", "time", "weighted")
#: Contact of the double stance (both toes on the floor), allowed as the first phase only.
DOUBLE_STANCE = "F:floor+R:floor"
TRANSCRIPTIONS = ("hermite-simpson", "radau")
#: Cold-start stance guesses (``[initial] stance_guess``, :mod:`catjump_opt.jump.guess`):
#: ``"hermite"`` kinematic cubic interpolation (default), ``"momentum"`` reshaped to satisfy
#: the unactuated equation of motion and the friction cone (:mod:`jump.stance_guess`).
STANCE_GUESSES = ("hermite", "momentum")


#: Defaults of the start-of-jump settings in ``[initial]`` (see ``jump.problem.start_constraints``).
START_DEFAULTS = {"release_accel": 2.0, "release_phase_accel": 0.0, "min_normal_force": 0.1,
                  "max_start_accel": 100.0}


@dataclass(frozen=True)
class PhaseConfig:
    """One phase of the jump.

    Attributes
    ----------
    name : str
        Unique phase name (used in outputs).
    contact : str
        ``'flight'`` or ``'<toe>:<surface>'`` with toe ``F``/``R`` and surface
        ``floor``/``wall``/``roof``: the toe pinned during the phase; or ``'F:floor+R:floor'``, the
        double stance (both toes on the floor, the hind toe pinned, the fore toe held by a
        contact force until it is released at the phase end), only as the first phase and
        followed by ``'R:floor'``.
    duration : (float, float)
        Bounds of the phase duration [s].
    intervals : int
        Number of collocation intervals.
    mesh : tuple of float or None
        Relative interval lengths (normalised by the engine); ``None`` is uniform.
    torque_rate_max : float or None
        This phase's torque-rate bound [N·m/s] (overrides ``limits.torque_rate_max``; needs
        torques as states).
    """

    name: str
    contact: str
    duration: tuple[float, float]
    intervals: int
    mesh: tuple[float, ...] | None = None
    torque_rate_max: float | None = None

    @property
    def is_flight(self) -> bool:
        return self.contact == "flight"

    @property
    def is_double(self) -> bool:
        """Both toes on the floor (``'F:floor+R:floor'``): hind toe pinned, fore toe held."""
        return self.contact == DOUBLE_STANCE

    @property
    def toe(self) -> str | None:
        """The pinned toe (``'R'`` in the double stance)."""
        if self.is_flight:
            return None
        return "R" if self.is_double else self.contact.split(":")[0]

    @property
    def surface(self) -> str | None:
        if self.is_flight:
            return None
        return "floor" if self.is_double else self.contact.split(":")[1]


@dataclass(frozen=True)
class ProblemConfig:
    """A validated jump problem.

    Attributes
    ----------
    name : str
    robot : RobotParams
    env : Environment
    phases : tuple of PhaseConfig
    tau_max : float
        Motor torque limit [N·m] for all six motors.
    torque_rate_max : float
        Bound of every motor's torque rate [N·m/s] (needs torques as states, see
        ``torque_rate_weight``); ``inf`` by default.
    joint_limits : dict chain -> ((lo2, lo3, lo4), (hi2, hi3, hi4)) [rad]
    objective : str
        ``'effort'`` (integral of squared torques [N²·m²·s]), ``'time'`` (total duration [s]) or
        ``'weighted'`` (``w_effort * effort + w_time * time``).
    weights : dict with ``effort`` and ``time``
    transcription : str
    degree : int
        Radau degree (ignored for Hermite-Simpson).
    initial : dict
        Initial posture settings (see README).
    landing_margin : float
        Minimum distance of the landing toe beyond the roof edge [m].
    clearance_smoothing : float
        Smoothing length of the corner clearance [m].
    torque_rate_weight : float
        Weight ``w`` of ``w * integral of |dtau/dt|^2`` [s²]; when > 0 the torques become
        states (controls are their rates), which makes them continuous within each phase.
    regular_switches : bool
        Contact switches without degenerate rows (``problem.regular_switches``): at a lift-off
        the whole toe force is zero and the stance's normal-force and friction-cone rows hold
        at its interior points only; a flight's landing toe clears the floor and the block at
        the flight's interior points only (the impact puts it on the surface).  Off by
        default (the rows of the shipped configs).
    drop_implied_floor_rows : bool
        Leave out the floor rows of the link midpoints whose two ends have floor rows at every
        point of the phase (``problem.drop_implied_floor_rows``): a link is straight, so those
        rows are implied and the feasible set is the same, with a smaller KKT system and
        another Ipopt path (:func:`catjump_opt.jump.phases.implied_floor_points`; on the
        wall-and-roof jump 714 of 6,034 rows).  ``catjump check`` still checks every point.
        Off by default.
    normal_force_margin : float
        Lower bound of every stance's normal force, as a fraction of the robot's weight m g,
        at every collocation point except a lift-off (where the force is zero).
    landing_floor_clearance : float
        At the end of the last phase every robot point but the landing toe is at least this
        high above the floor [m] (0: only not below it).  The wall-and-roof jump otherwise
        ends with the hanging rear toe a few mm above the floor and descending.
    flight_block_margin : float
        In a flight, every point of the chain whose toe neither left a surface at the start
        nor lands at the end keeps at least this clearance from the wall-and-roof block [m]
        (0: only outside it).  The resolved wall jump otherwise passes the fore toe within
        millimetres of the wall just before the kick.
    landing_block_margin : float
        In the last phase, when it is a single stance (the landing), every robot point but
        the landing toe keeps at least this clearance from the wall-and-roof block [m] (0: only
        outside it).  The resolved wall jump otherwise ends with the hanging rear toe 2-8 mm
        from the wall and the fore foot's midpoint 3 mm from the roof edge, where a perturbed
        robot touches them.
    impact_start_forces : bool
        After every touchdown, the stance's toe force at the first instant (the post-impact
        state, the torques there, the accelerations from the equations of motion as link
        variables) has a non-negative normal part inside the friction cone
        (``problem.impact_start_forces``).  Radau puts no collocation point at a phase's
        start, so otherwise nothing constrains the force there.  Needs torque states
        (``torque_rate_weight > 0``).
    impact_start_cone : float
        Fraction of the friction coefficient used by those start rows
        (``problem.impact_start_cone``, in (0, 1], default 1): below 1 the start force keeps
        a margin inside the cone (the optimum otherwise sits on its boundary).
    cone_fraction : float
        ``problem.cone_fraction`` in (0, 1], default 1: the plan's friction cones (stance paths,
        impact impulses, start-of-stance forces, the crouch) use ``cone_fraction * mu`` of
        ``environment.mu``, which the simulator keeps: a friction margin, so that a perturbed
        robot following the plan stays inside the real cone (:meth:`plan_mu`).
    ipopt : dict
        Ipopt options passed through.
    parallel : str
        ``'serial'`` or ``'thread'``: evaluation of the per-interval functions and their
        derivatives mapped over the mesh (``[solver] parallel``).  Measured on 2 cores,
        wall-and-roof jump: threads were slower (49.7 vs 32.1 ms per iteration; the per-phase
        maps of 5-12 intervals are too small), so ``'serial'`` is the default.
    coarse_start : int
        ``[solver] coarse_start`` (integer >= 1, default 1 = off): with ``k > 1`` the jump is
        first solved cold on every phase's intervals divided by ``k`` (at least 2; custom
        ``mesh`` lengths merged group by group, see :func:`with_intervals`), and the config's
        own mesh is then solved from that solution (mesh continuation,
        :func:`catjump_opt.jump.solve.solve_jump`).
    warm_predictor : bool
        ``[solver] warm_predictor`` (default true): a warm start on the same mesh whose
        bounds changed (a moved roof or wall, a new crouch) is first moved along the previous
        solution's tangent (:mod:`catjump_opt.ocp.sensitivity`).
    raw : dict
        The config as resolved (for ``solution.json``).
    """

    name: str
    robot: RobotParams
    env: Environment
    phases: tuple[PhaseConfig, ...]
    tau_max: float = 10.0
    torque_rate_max: float = math.inf
    joint_limits: Mapping[str, tuple[tuple[float, ...], tuple[float, ...]]] = field(
        default_factory=lambda: dict(DEFAULT_JOINT_LIMITS)
    )
    objective: str = "effort"
    weights: Mapping[str, float] = field(default_factory=lambda: {"effort": 1.0, "time": 0.0})
    transcription: str = "hermite-simpson"
    degree: int = 3
    initial: Mapping[str, Any] = field(default_factory=dict)
    landing_margin: float = 0.03
    clearance_smoothing: float = 0.005
    torque_rate_weight: float = 0.0
    normal_force_margin: float = 0.0
    regular_switches: bool = False
    drop_implied_floor_rows: bool = False
    landing_floor_clearance: float = 0.0
    flight_block_margin: float = 0.0
    landing_block_margin: float = 0.0
    impact_start_forces: bool = False
    impact_start_cone: float = 1.0
    cone_fraction: float = 1.0
    ipopt: Mapping[str, Any] = field(default_factory=dict)
    parallel: str = "serial"
    coarse_start: int = 1
    warm_predictor: bool = True
    raw: Mapping[str, Any] = field(default_factory=dict)

    def plan_mu(self, surface: str) -> float:
        """Friction coefficient the plan uses on ``surface``: ``cone_fraction * env.mu``."""
        return self.cone_fraction * self.env.mu(surface)

    def start(self, key: str) -> float:
        """A start-of-jump setting of ``initial`` (:data:`START_DEFAULTS` if absent)."""
        return float(self.initial.get(key, START_DEFAULTS[key]))

    def phase(self, name: str) -> PhaseConfig:
        for p in self.phases:
            if p.name == name:
                return p
        raise KeyError(name)


def _number(v: Any, path: str, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(path, f"expected a finite number, got {v!r}")
    if positive and v <= 0:
        raise ConfigError(path, f"must be > 0, got {v}")
    if nonneg and v < 0:
        raise ConfigError(path, f"must be >= 0, got {v}")
    return float(v)


def _flag(table: Mapping[str, Any], key: str, default: bool, path: str) -> bool:
    """``table[key]`` (default ``default``), which must be true or false (``path.key``)."""
    v = table.get(key, default)
    if not isinstance(v, bool):
        raise ConfigError(f"{path}.{key}", f"expected true or false, got {v!r}")
    return v


def _table(cfg: Mapping[str, Any], key: str, path: str) -> dict:
    v = cfg.get(key, {})
    if not isinstance(v, dict):
        raise ConfigError(path, f"expected a table, got {type(v).__name__}")
    return v


def _keys(table: Mapping[str, Any], allowed: set[str], path: str) -> None:
    for k in table:
        if k not in allowed:
            raise ConfigError(f"{path}.{k}" if path else k,
                              f"unknown key; allowed: {', '.join(sorted(allowed))}")


def _phase(entry: Any, i: int) -> PhaseConfig:
    path = f"phases[{i}]"
    if not isinstance(entry, dict):
        raise ConfigError(path, "expected a table")
    _keys(entry, {"name", "contact", "duration", "intervals", "mesh", "torque_rate_max"}, path)
    name = entry.get("name")
    if not isinstance(name, str) or not name.isidentifier():
        raise ConfigError(f"{path}.name", f"expected an identifier-like string, got {name!r}")
    contact = entry.get("contact")
    if not isinstance(contact, str):
        raise ConfigError(f"{path}.contact", f"expected 'flight' or 'TOE:SURFACE', got {contact!r}")
    if "+" in contact and contact != DOUBLE_STANCE:
        raise ConfigError(f"{path}.contact",
                          f"a double stance is on the floor only ({DOUBLE_STANCE!r}), got "
                          f"{contact!r}")
    if contact not in ("flight", DOUBLE_STANCE):
        parts = contact.split(":")
        if len(parts) != 2 or parts[0] not in ("F", "R"):
            raise ConfigError(f"{path}.contact",
                              f"expected 'flight' or 'F:SURFACE'/'R:SURFACE', got {contact!r}")
        if parts[1] not in SURFACES:
            raise ConfigError(f"{path}.contact",
                              f"unknown surface {parts[1]!r}; "
                              f"known surfaces: {', '.join(SURFACES)}")
    dur = entry.get("duration")
    if not isinstance(dur, dict):
        raise ConfigError(f"{path}.duration", "expected a table {min = .., max = ..} in s")
    _keys(dur, {"min", "max"}, f"{path}.duration")
    for k in ("min", "max"):
        if k not in dur:
            raise ConfigError(f"{path}.duration.{k}", "missing")
    lo = _number(dur["min"], f"{path}.duration.min", positive=True)
    hi = _number(dur["max"], f"{path}.duration.max", positive=True)
    if lo > hi:
        raise ConfigError(f"{path}.duration.max", f"max ({hi}) is below min ({lo})")
    n = entry.get("intervals", 10)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1 or n > 1000:
        raise ConfigError(f"{path}.intervals", f"expected an integer in [1, 1000], got {n!r}")
    mesh = entry.get("mesh")
    if mesh is not None:
        if not isinstance(mesh, list) or len(mesh) != n:
            raise ConfigError(f"{path}.mesh",
                              f"expected a list of {n} relative interval lengths (one per "
                              f"interval), got {mesh!r}")
        mesh = tuple(_number(v, f"{path}.mesh[{j}]", positive=True) for j, v in enumerate(mesh))
    rate = entry.get("torque_rate_max")
    if rate is not None:
        rate = _number(rate, f"{path}.torque_rate_max", positive=True)
    return PhaseConfig(name=name, contact=contact, duration=(lo, hi), intervals=n, mesh=mesh,
                       torque_rate_max=rate)


def check_sequence(phases: tuple[PhaseConfig, ...]) -> None:
    """Refuse phase sequences the jump builder cannot represent.

    Rules: at least two phases; the first is a stance on the floor (the robot starts at rest
    on the floor); stance and flight alternate (a stance is left by lift-off, a flight ends by
    a touchdown impact), except that a first double stance ``'F:floor+R:floor'`` is followed by the
    hind-toe stance ``'R:floor'`` (the fore toe's release); the last phase is a stance (the
    landing).
    """
    if len(phases) < 2:
        raise ConfigError("phases", "need at least two phases (a stance and a flight)")
    names = [p.name for p in phases]
    for i, n in enumerate(names):
        if names.index(n) != i:
            raise ConfigError(f"phases[{i}].name", f"duplicate phase name {n!r}")
    if phases[0].is_flight or phases[0].surface != "floor":
        raise ConfigError("phases[0].contact", "the first phase must be a stance on the floor")
    for i, p in enumerate(phases):
        if p.is_double and i > 0:
            raise ConfigError(f"phases[{i}].contact",
                              f"a double stance ({DOUBLE_STANCE!r}) can only be the first phase "
                              "(the crouch, before the fore toe is released)")
    if phases[0].is_double and phases[1].contact != "R:floor":
        raise ConfigError("phases[1].contact",
                          f"the double stance releases the fore toe: it must be followed by "
                          f"'R:floor', got {phases[1].contact!r}")
    if phases[-1].is_flight:
        raise ConfigError(f"phases[{len(phases) - 1}].contact",
                          "the last phase must be a stance (the landing)")
    for i in range(1, len(phases)):
        if i == 1 and phases[0].is_double:
            continue
        if phases[i].is_flight == phases[i - 1].is_flight:
            kind = "flight" if phases[i].is_flight else "stance"
            raise ConfigError(f"phases[{i}].contact",
                              f"impossible sequence: a {kind} cannot follow a {kind}; stance "
                              "and flight phases must alternate")


def _mu_fraction(prob: Mapping[str, Any], key: str) -> float:
    """``problem.<key>``: a fraction of the friction coefficient in (0, 1], default 1."""
    v = _number(prob.get(key, 1.0), f"problem.{key}", positive=True)
    if v > 1.0:
        raise ConfigError(f"problem.{key}", f"expected a fraction of mu in (0, 1], got {v!r}")
    return v


def parse_config(cfg: Mapping[str, Any], name: str = "problem") -> ProblemConfig:
    """Validate a config mapping (as read from TOML) into a :class:`ProblemConfig`."""
    if not isinstance(cfg, Mapping):
        raise ConfigError("", "config must be a table")
    _keys(cfg, {"problem", "robot", "environment", "limits", "initial", "solver", "phases"}, "")
    prob = _table(cfg, "problem", "problem")
    _keys(prob, {"name", "objective", "weights", "transcription", "degree", "landing_margin",
                 "clearance_smoothing", "description", "torque_rate_weight",
                 "normal_force_margin", "regular_switches", "drop_implied_floor_rows",
                 "landing_floor_clearance",
                 "flight_block_margin", "landing_block_margin", "impact_start_forces",
                 "impact_start_cone", "cone_fraction"},
          "problem")
    regular = _flag(prob, "regular_switches", False, "problem")
    drop_implied = _flag(prob, "drop_implied_floor_rows", False, "problem")
    torque_rate_weight = _number(prob.get("torque_rate_weight", 0.0),
                                 "problem.torque_rate_weight", nonneg=True)
    start_forces = _flag(prob, "impact_start_forces", False, "problem")
    start_cone = _mu_fraction(prob, "impact_start_cone")
    cone_fraction = _mu_fraction(prob, "cone_fraction")
    if start_forces and torque_rate_weight == 0:
        raise ConfigError("problem.impact_start_forces",
                          "needs torques as states (problem.torque_rate_weight > 0): the torque "
                          "at a stance's first instant is then a decision variable")
    robot = robot_from_table(_table(cfg, "robot", "robot"))
    env: Environment = environment_from_table(_table(cfg, "environment", "environment"))

    lim = _table(cfg, "limits", "limits")
    _keys(lim, {"tau_max", "joint_min", "joint_max", "torque_rate_max"}, "limits")
    tau_max = _number(lim.get("tau_max", 10.0), "limits.tau_max", positive=True)
    rate_max = (_number(lim["torque_rate_max"], "limits.torque_rate_max", positive=True)
                if "torque_rate_max" in lim else math.inf)
    if math.isfinite(rate_max) and torque_rate_weight == 0:
        raise ConfigError("limits.torque_rate_max",
                          "needs the torques as states: set problem.torque_rate_weight > 0")
    jl = {c: (tuple(DEFAULT_JOINT_LIMITS[c][0]), tuple(DEFAULT_JOINT_LIMITS[c][1]))
          for c in ("F", "R")}
    for key, side in (("joint_min", 0), ("joint_max", 1)):
        if key in lim:
            t = lim[key]
            if not isinstance(t, dict):
                raise ConfigError(f"limits.{key}", "expected a table {F = [..3], R = [..3]}")
            _keys(t, {"F", "R"}, f"limits.{key}")
            for c, v in t.items():
                if not isinstance(v, list) or len(v) != 3:
                    raise ConfigError(f"limits.{key}.{c}", "expected 3 angles [rad] (joints 2-4)")
                vals = tuple(_number(x, f"limits.{key}.{c}[{j}]") for j, x in enumerate(v))
                lo, hi = jl[c]
                jl[c] = (vals, hi) if side == 0 else (lo, vals)
    for c in ("F", "R"):
        for j in range(3):
            if jl[c][0][j] >= jl[c][1][j]:
                raise ConfigError(f"limits.joint_max.{c}[{j}]",
                                  f"max ({jl[c][1][j]}) must exceed min ({jl[c][0][j]})")

    objective = prob.get("objective", "effort")
    if objective not in OBJECTIVES:
        raise ConfigError("problem.objective", f"expected one of {OBJECTIVES}, got {objective!r}")
    weights = {"effort": 1.0, "time": 0.0}
    w = prob.get("weights", {})
    if not isinstance(w, dict):
        raise ConfigError("problem.weights", "expected a table {effort = .., time = ..}")
    _keys(w, {"effort", "time"}, "problem.weights")
    for k, v in w.items():
        weights[k] = _number(v, f"problem.weights.{k}", nonneg=True)
    tr = prob.get("transcription", "hermite-simpson")
    if tr not in TRANSCRIPTIONS:
        raise ConfigError("problem.transcription", f"expected one of {TRANSCRIPTIONS}, got {tr!r}")
    degree = prob.get("degree", 3)
    if isinstance(degree, bool) or not isinstance(degree, int) or not 1 <= degree <= 9:
        raise ConfigError("problem.degree", f"expected an integer in [1, 9], got {degree!r}")

    init = _table(cfg, "initial", "initial")
    _keys(init, {"posture", "rear_toe_x", "direction", "joints", "release_accel",
                 "release_phase_accel",
                 "min_normal_force", "max_start_accel", "stance_guess"}, "initial")
    posture = init.get("posture", "manipulability")
    if posture not in ("manipulability", "joints"):
        raise ConfigError("initial.posture",
                          f"expected 'manipulability' or 'joints', got {posture!r}")
    rear_toe_x = _number(init.get("rear_toe_x", 0.15), "initial.rear_toe_x")
    if rear_toe_x <= env.wall_x:
        raise ConfigError("initial.rear_toe_x", f"must be right of the wall (> {env.wall_x} m)")
    direction = init.get("direction", [-0.5, 0.866])
    if not isinstance(direction, list) or len(direction) != 2:
        raise ConfigError("initial.direction", "expected [dx, dy] (a jump direction)")
    direction = [_number(x, f"initial.direction[{i}]") for i, x in enumerate(direction)]
    if math.hypot(*direction) == 0:
        raise ConfigError("initial.direction", "must not be zero")
    stance_guess = init.get("stance_guess", "hermite")
    if stance_guess not in STANCE_GUESSES:
        raise ConfigError("initial.stance_guess",
                          f"expected one of {STANCE_GUESSES}, got {stance_guess!r}")
    joints = None
    if posture == "joints":
        joints = init.get("joints")
        if not isinstance(joints, list) or len(joints) != 6:
            raise ConfigError("initial.joints",
                              "expected 6 angles [th_F2, th_F3, th_F4, th_R2, th_R3, th_R4] [rad]")
        joints = [_number(x, f"initial.joints[{i}]") for i, x in enumerate(joints)]

    solver = _table(cfg, "solver", "solver")
    _keys(solver, {"ipopt", "parallel", "coarse_start", "warm_predictor"}, "solver")
    ipopt = solver.get("ipopt", {})
    if not isinstance(ipopt, dict):
        raise ConfigError("solver.ipopt", "expected a table of Ipopt options")
    parallel = solver.get("parallel", "serial")
    if parallel not in ("serial", "thread"):
        raise ConfigError("solver.parallel", f"expected 'serial' or 'thread', got {parallel!r}")
    coarse = solver.get("coarse_start", 1)
    if isinstance(coarse, bool) or not isinstance(coarse, int) or coarse < 1:
        raise ConfigError("solver.coarse_start",
                          f"expected an integer >= 1 (1 = off), got {coarse!r}")
    predictor = _flag(solver, "warm_predictor", True, "solver")

    raw_phases = cfg.get("phases")
    if not isinstance(raw_phases, list) or not raw_phases:
        raise ConfigError("phases", "expected an array of tables [[phases]]")
    phases = tuple(_phase(e, i) for i, e in enumerate(raw_phases))
    check_sequence(phases)
    for i, p in enumerate(phases):
        if p.torque_rate_max is not None and torque_rate_weight == 0:
            raise ConfigError(f"phases[{i}].torque_rate_max",
                              "needs the torques as states: set problem.torque_rate_weight > 0")
        if p.surface == "roof" and p.toe == "R":
            raise ConfigError(f"phases[{i}].contact", "landing on the roof is with the fore toe F")

    return ProblemConfig(
        name=str(prob.get("name", name)),
        robot=robot,
        env=env,
        phases=phases,
        tau_max=tau_max,
        torque_rate_max=rate_max,
        joint_limits=jl,
        objective=objective,
        weights=weights,
        transcription=tr,
        degree=degree,
        initial={"posture": posture, "rear_toe_x": rear_toe_x, "direction": direction,
                 "joints": joints, "stance_guess": stance_guess,
                 **{k: _number(init.get(k, v), f"initial.{k}", nonneg=True,
                               positive=k == "max_start_accel")
                    for k, v in START_DEFAULTS.items()}},
        landing_margin=_number(prob.get("landing_margin", 0.03), "problem.landing_margin",
                               nonneg=True),
        clearance_smoothing=_number(prob.get("clearance_smoothing", 0.005),
                                    "problem.clearance_smoothing", positive=True),
        torque_rate_weight=torque_rate_weight,
        normal_force_margin=_number(prob.get("normal_force_margin", 0.0),
                                    "problem.normal_force_margin", nonneg=True),
        regular_switches=regular,
        drop_implied_floor_rows=drop_implied,
        landing_floor_clearance=_number(prob.get("landing_floor_clearance", 0.0),
                                        "problem.landing_floor_clearance", nonneg=True),
        flight_block_margin=_number(prob.get("flight_block_margin", 0.0),
                                    "problem.flight_block_margin", nonneg=True),
        landing_block_margin=_number(prob.get("landing_block_margin", 0.0),
                                     "problem.landing_block_margin", nonneg=True),
        impact_start_forces=start_forces,
        impact_start_cone=start_cone,
        cone_fraction=cone_fraction,
        ipopt=dict(ipopt),
        parallel=parallel,
        coarse_start=coarse,
        warm_predictor=predictor,
        raw=dict(cfg),
    )


def with_intervals(cfg: ProblemConfig, factor: float = 1.0, divisor: int = 1,
                   minimum: int = 2) -> ProblemConfig:
    """``cfg`` with every phase's intervals scaled by ``factor / divisor`` (at least ``minimum``).

    A phase with custom relative interval lengths (``mesh``) keeps its grading: with an
    integer ``factor`` (and ``divisor`` 1) each interval is split into ``factor`` equal parts;
    with fewer intervals the old ones are merged into the new count by consecutive groups
    (``numpy.array_split`` sizes, so the grading is kept where it was fine); any other
    increase gives a uniform mesh.  Nothing else changes (``raw`` keeps the file's values).
    """
    if not (math.isfinite(factor) and factor > 0):
        raise ConfigError("factor", f"must be a finite number > 0, got {factor!r}")
    if isinstance(divisor, bool) or not isinstance(divisor, int) or divisor < 1:
        raise ConfigError("divisor", f"must be an integer >= 1, got {divisor!r}")
    phases = []
    for pc in cfg.phases:
        n = max(minimum, int(round(pc.intervals * factor / divisor)))
        mesh = pc.mesh
        if mesh is not None and n != pc.intervals:
            old = np.asarray(mesh, dtype=float)
            if divisor == 1 and float(factor).is_integer() and n == pc.intervals * factor:
                mesh = tuple(np.repeat(old / factor, int(factor)).tolist())
            elif n < pc.intervals:
                mesh = tuple(float(g.sum()) for g in np.array_split(old, n))
            else:
                mesh = None
        phases.append(replace(pc, intervals=n, mesh=mesh))
    return replace(cfg, phases=tuple(phases))


def load_config(path: str | Path) -> ProblemConfig:
    """Read and validate a TOML problem config."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(str(path), f"cannot read config: {e.strerror}") from None
    try:
        cfg = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(str(path), f"not valid TOML: {e}") from None
    return parse_config(cfg, name=path.stem)
