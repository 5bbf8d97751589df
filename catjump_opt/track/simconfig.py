"""``catjump simulate``: one simulation from a TOML config.

Config (all tables optional except where noted; unknown keys are refused)::

    [simulate]
    duration = 0.5            # s (required unless a reference gives it)
    reference = "runs/jump"   # run folder, needed by open-loop / tvlqr
    start_phase = "kick"      # optional: follow the reference from this phase
    max_step = 5e-4           # s, RK4 step
    sliding = false           # true: Coulomb sliding contacts in the plant (a toe whose
                              # no-slip force or impulse leaves the friction cone slides)

    [initial]
    state = "crouch"          # "crouch" (default crouch, both toes on the floor, at rest),
                              # "reference" (the reference's first state) or "custom"
    q = [...]                 # 12 values, with state = "custom"
    dq = [...]                # 12 values (default zeros)
    mode = "F:floor+R:floor"  # contact mode of the custom state

    [controller]
    kind = "hold"             # hold | zero | open-loop | tvlqr
    kp = 20.0                 # N·m/rad   (hold: PD to the initial joint angles)
    kd = 0.5                  # N·m·s/rad
    tau_max = 10.0            # N·m
    dt = 1e-3                 # s, control period

    [disturbance]             # piecewise-constant torques
    bound = 0.0               # N·m
    period = 0.02             # s
    seed = 0

    [mismatch]
    mass_error = 0.0          # link masses ×U[1-e, 1+e]
    seed = 0

    [robot] / [environment]   # as in problem configs (nominal model of the controller)

Errors name the key path (``controller.kind``, ``initial.q``, ...).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.params import (
    Environment,
    RobotParams,
    environment_from_table,
    robot_from_table,
)

KINDS = ("hold", "zero", "open-loop", "tvlqr")
STATES = ("crouch", "reference", "custom")


@dataclass(frozen=True)
class SimulateConfig:
    """A validated ``catjump simulate`` config."""

    duration: float | None
    reference: str | None
    start_phase: str | None
    max_step: float
    state: str
    q: tuple[float, ...] | None
    dq: tuple[float, ...] | None
    mode: str | None
    kind: str
    kp: float
    kd: float
    tau_max: float
    dt: float
    disturbance: float
    disturbance_period: float
    disturbance_seed: int
    mass_error: float
    mismatch_seed: int
    sliding: bool
    robot: RobotParams
    env: Environment


def _table(cfg: Mapping[str, Any], key: str) -> dict:
    t = cfg.get(key, {})
    if not isinstance(t, dict):
        raise ConfigError(key, "expected a table")
    return t


def _keys(t: Mapping[str, Any], allowed: set[str], path: str) -> None:
    for k in t:
        if k not in allowed:
            raise ConfigError(f"{path}.{k}", f"unknown key; allowed: {', '.join(sorted(allowed))}")


def _num(v: Any, path: str, lo: float | None = None, strict: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(path, f"expected a finite number, got {v!r}")
    if lo is not None and (v <= lo if strict else v < lo):
        raise ConfigError(path, f"must be {'>' if strict else '>='} {lo}, got {v!r}")
    return float(v)


def _int(v: Any, path: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ConfigError(path, f"expected an integer, got {v!r}")
    return v


def _vec(v: Any, n: int, path: str) -> tuple[float, ...]:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ConfigError(path, f"expected a list of {n} numbers, got {v!r}")
    return tuple(_num(x, f"{path}[{i}]") for i, x in enumerate(v))


def parse_simulate_config(cfg: Mapping[str, Any], base: Path | None = None) -> SimulateConfig:
    """Validate a config mapping (relative ``reference`` paths resolve against ``base``)."""
    if not isinstance(cfg, Mapping):
        raise ConfigError("", "expected a table")
    _keys(cfg, {"simulate", "initial", "controller", "disturbance", "mismatch", "robot",
                "environment"}, "")
    sim = _table(cfg, "simulate")
    _keys(sim, {"duration", "reference", "start_phase", "max_step", "sliding"}, "simulate")
    sliding = sim.get("sliding", False)
    if not isinstance(sliding, bool):
        raise ConfigError("simulate.sliding", f"expected true or false, got {sliding!r}")
    ini = _table(cfg, "initial")
    _keys(ini, {"state", "q", "dq", "mode"}, "initial")
    ctl = _table(cfg, "controller")
    _keys(ctl, {"kind", "kp", "kd", "tau_max", "dt"}, "controller")
    dis = _table(cfg, "disturbance")
    _keys(dis, {"bound", "period", "seed"}, "disturbance")
    mis = _table(cfg, "mismatch")
    _keys(mis, {"mass_error", "seed"}, "mismatch")
    duration = (_num(sim["duration"], "simulate.duration", 0.0, strict=True)
                if "duration" in sim else None)
    reference = sim.get("reference")
    if reference is not None:
        if not isinstance(reference, str):
            raise ConfigError("simulate.reference", f"expected a path string, got {reference!r}")
        p = Path(reference)
        if not p.is_absolute() and base is not None:
            p = base / p
        if not (p / "trajectory.csv").exists():
            raise ConfigError("simulate.reference", f"{p} is not a run folder "
                              "(no trajectory.csv)")
        reference = str(p)
    start_phase = sim.get("start_phase")
    if start_phase is not None and not isinstance(start_phase, str):
        raise ConfigError("simulate.start_phase", f"expected a phase name, got {start_phase!r}")
    kind = ctl.get("kind", "hold")
    if kind not in KINDS:
        raise ConfigError("controller.kind", f"expected one of {KINDS}, got {kind!r}")
    if kind in ("open-loop", "tvlqr") and reference is None:
        raise ConfigError("simulate.reference", f"controller.kind = {kind!r} needs a reference")
    state = ini.get("state", "reference" if reference is not None else "crouch")
    if state not in STATES:
        raise ConfigError("initial.state", f"expected one of {STATES}, got {state!r}")
    if state == "reference" and reference is None:
        raise ConfigError("initial.state", "'reference' needs simulate.reference")
    q = dq = mode = None
    if state == "custom":
        if "q" not in ini:
            raise ConfigError("initial.q", "missing (needed with state = 'custom')")
        q = _vec(ini["q"], 12, "initial.q")
        dq = _vec(ini.get("dq", [0.0] * 12), 12, "initial.dq")
        mode = ini.get("mode", "F:floor+R:floor")
        if not isinstance(mode, str):
            raise ConfigError("initial.mode", f"expected a mode label, got {mode!r}")
    elif any(k in ini for k in ("q", "dq", "mode")):
        raise ConfigError("initial.q", f"q/dq/mode are only used with state = 'custom' "
                          f"(state is {state!r})")
    if duration is None and reference is None:
        raise ConfigError("simulate.duration", "missing (no reference to take it from)")
    return SimulateConfig(
        duration=duration, reference=reference, start_phase=start_phase,
        max_step=_num(sim.get("max_step", 5e-4), "simulate.max_step", 0.0, strict=True),
        state=state, q=q, dq=dq, mode=mode, kind=kind,
        kp=_num(ctl.get("kp", 20.0), "controller.kp", 0.0),
        kd=_num(ctl.get("kd", 0.5), "controller.kd", 0.0),
        tau_max=_num(ctl.get("tau_max", 10.0), "controller.tau_max", 0.0, strict=True),
        dt=_num(ctl.get("dt", 1e-3), "controller.dt", 0.0, strict=True),
        disturbance=_num(dis.get("bound", 0.0), "disturbance.bound", 0.0),
        disturbance_period=_num(dis.get("period", 0.02), "disturbance.period", 0.0, strict=True),
        disturbance_seed=_int(dis.get("seed", 0), "disturbance.seed"),
        mass_error=_num(mis.get("mass_error", 0.0), "mismatch.mass_error", 0.0),
        mismatch_seed=_int(mis.get("seed", 0), "mismatch.seed"),
        sliding=sliding,
        robot=robot_from_table(cfg.get("robot"), "robot") if "robot" in cfg else RobotParams(),
        env=environment_from_table(cfg.get("environment"), "environment")
        if "environment" in cfg else Environment(),
    )


def load_simulate_config(path: str | Path) -> SimulateConfig:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise CatjumpError(f"{path}: cannot read: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(str(path), f"invalid TOML: {e}") from None
    return parse_simulate_config(data, path.parent)


def crouch_state(params: RobotParams, env: Environment) -> np.ndarray:
    """The default crouch (both toes on the floor, rear toe at x = 0.15 m), at rest (24,)."""
    from catjump_opt.config import DEFAULT_CROUCH
    from catjump_opt.jump.problem import level_crouch
    from catjump_opt.model.coordinates import build_view

    minimal = build_view("minimal", params)
    qm = level_crouch(minimal, DEFAULT_CROUCH, 0.15, env.floor_y)
    q = np.array(minimal.to_redundant(qm, [])).ravel()
    return np.concatenate([q, np.zeros(12)])


class HoldController:
    """PD on the six motor joints to fixed angles, saturated (``(t, x, mode) -> tau``)."""

    def __init__(self, q_target: np.ndarray, kp: float, kd: float, tau_max: float):
        from catjump_opt.model.robot import TAU_INDEX

        self.idx = np.array(TAU_INDEX)
        self.target = np.asarray(q_target, dtype=float)[self.idx]
        self.kp, self.kd, self.tau_max = kp, kd, tau_max
        self.n_calls = self.n_saturated = 0

    def __call__(self, t: float, x: np.ndarray, mode: str) -> np.ndarray:
        self.n_calls += 1
        u = self.kp * (self.target - x[self.idx]) - self.kd * x[12 + self.idx]
        if np.any(np.abs(u) > self.tau_max):
            self.n_saturated += 1
        return np.clip(u, -self.tau_max, self.tau_max)


def run_simulate(cfg: SimulateConfig):
    """Run the simulation of ``cfg``: returns ``(SimResult, RobotHybrid, controller)``."""
    from catjump_opt.sim import ControlSchedule, IntegratorOptions, RunOptions, Simulator
    from catjump_opt.sim.robot import build_robot_hybrid
    from catjump_opt.track.plant import PlantSpec

    ref = None
    if cfg.reference is not None:
        from catjump_opt.track.reference import load_reference

        ref = load_reference(cfg.reference, cfg.dt, cfg.start_phase)
    nominal = ref.params if ref is not None else cfg.robot
    env = ref.env if ref is not None else cfg.env
    plant = PlantSpec(mass_error=cfg.mass_error, seed=cfg.mismatch_seed)
    hy = build_robot_hybrid(plant.params(nominal), env, sliding=cfg.sliding)
    if cfg.state == "crouch":
        x0, mode = crouch_state(nominal, env), "F:floor+R:floor"
    elif cfg.state == "reference":
        x0, mode = ref.x0, ref.phases[0].label
    else:
        x0, mode = np.r_[cfg.q, cfg.dq], cfg.mode
    hy.contact_mode(mode)  # validates the label
    x0 = hy.consistent_state(x0, mode)
    duration = cfg.duration if cfg.duration is not None else ref.t_end
    if cfg.kind == "hold":
        ctrl = HoldController(x0[:12], cfg.kp, cfg.kd, cfg.tau_max)
    elif cfg.kind == "zero":
        ctrl = HoldController(x0[:12], 0.0, 0.0, cfg.tau_max)
    elif cfg.kind == "open-loop":
        from catjump_opt.track.controller import OpenLoopController

        ctrl = OpenLoopController(ref)
    else:
        from catjump_opt.control.tvlqr import design_tvlqr
        from catjump_opt.track.controller import PhaseTracker

        ctrl = PhaseTracker(ref, design_tvlqr(ref))
    dist = PlantSpec(disturbance=cfg.disturbance, disturbance_period=cfg.disturbance_period,
                     seed=cfg.disturbance_seed).disturbance_signal(duration + 1.0)
    sim = Simulator(hy.system, IntegratorOptions(method="rk4"))
    res = sim.run(x0, mode, (0.0, duration), ctrl, ControlSchedule.continuous(cfg.dt), dist,
                  options=RunOptions(max_step=cfg.max_step))
    return res, hy, ctrl
