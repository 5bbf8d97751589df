"""One tracking run: the reference, a controller, a (perturbed) plant, the simulator, metrics.

The plant is :func:`catjump_opt.sim.robot.build_robot_hybrid` with the plant parameters of a
:class:`~catjump_opt.track.plant.PlantSpec`; the controller is evaluated every
``control_dt`` and right after every event (``ControlSchedule.continuous``), integration is
the Rosenbrock-W scheme (or RK4, ``RunSettings.integrator``) with steps of
``RunSettings.step``.  The run lasts the reference plus ``t_extra`` seconds (default 0: the
landing is judged at the end of the reference; afterwards the last law holds its final sample).

Landing (``landed``): at ``t_end - judge_margin`` the fore toe is pinned on the roof with no
other contact (mode ``F:roof``, the last phase's mode), it touched down on the roof before,
the run did not fail, and no robot point penetrated the floor or the wall-and-roof block by more
than ``penetration_tol`` up to then.  ``landed_at_end`` applies the same test at the very end
of the reference: the solved wall-and-roof jump ends with the rear toe 4 mm above the floor and
descending, so a run a millisecond late meets the floor there — the margin keeps that arrival,
which belongs to the next motion, from counting as a failed landing.  With sliding contacts
(``RunSettings.sliding``) the mode labels compare without their slide tags
(:func:`~catjump_opt.sim.robot.contact_label`): a fore toe sliding on the roof (``F:roof~left``)
is on the roof, and a touchdown into a sliding mode is a touchdown on that surface; the
landing error is still measured at the touchdown point.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from catjump_opt.control.tvlqr import TVLQRPolicy
from catjump_opt.errors import ConfigError, SimulationError
from catjump_opt.model.robot import CHAIN_OFFSET, robot_points
from catjump_opt.sim import ControlSchedule, IntegratorOptions, RunOptions, Simulator
from catjump_opt.sim.result import SimResult
from catjump_opt.sim.robot import RobotHybrid, build_robot_hybrid, contact_label
from catjump_opt.track.controller import (
    OpenLoopController,
    PhaseTracker,
    SensorNoise,
    TrackerOptions,
)
from catjump_opt.track.plant import PlantSpec
from catjump_opt.track.reference import Reference

CONTROLLERS = ("open-loop", "feedforward", "tvlqr", "ilc")


#: Default integration step [s] per integrator.
DEFAULT_STEP = {"rosw": 1e-3, "rk4": 5e-4, "cvodes": 1e-3}
#: Default adaptive sub-stepping (``IntegratorOptions.tol``, positions only) per integrator,
#: used when ``RunSettings.substeps`` is None: one sub-step per 1 ms period, refined where the
#: embedded ROS34PW2 estimate of the position error exceeds 1e-4 (docs/tracking.md, update
#: simspeed2: 1.2-1.3x faster than two fixed sub-steps and 10-60x closer to CVODES).
DEFAULT_TOL = {"rosw": 1e-4}
#: CVODES tolerances of ``RunSettings(integrator="cvodes")`` (the reference integration).
CVODES_TOL = 1e-11


@dataclass(frozen=True)
class RunSettings:
    """Numerical settings of a tracking run.

    Attributes
    ----------
    control_dt : float
        Controller period [s].
    max_step : float or None
        Integration step [s]; ``None``: the integrator's default (``DEFAULT_STEP``: 1 ms for
        ``"rosw"``, 0.5 ms for ``"rk4"``, the longest step at which RK4 stays stable on the
        robot's joint friction).  The controller is re-evaluated at the start of every step
        (and after every event), so the step is also the control period when it is shorter
        than ``control_dt``.
    jit_flags : tuple of str
        gcc flags of the JIT-compiled steps (the machine that runs them builds them).
    n_projection_iter : int
        Gauss-Newton position iterations of the per-step constraint projection
        (:func:`~catjump_opt.sim.robot.build_robot_hybrid`; 0 skips the position step: ~7 %
        faster but lets the position drift reach ~4e-6 over a jump, so 1 is kept).
    substeps : int or None
        Fixed integrator sub-steps per step (``IntegratorOptions.n_substeps``; the controller
        is still evaluated once per step); ``None``: for ``"rosw"`` adaptive sub-stepping
        (``DEFAULT_TOL``: one sub-step per period, refined where the embedded estimate of the
        position error exceeds 1e-4), 1 otherwise.
    integrator : {"rosw", "rk4", "cvodes"}
        ``"rosw"`` (default): the Rosenbrock-W method of :mod:`catjump_opt.sim.integrators`,
        linearly implicit in the joint friction; ``"rk4"``: classical RK4 (the previous
        default).  Either is fused with the projection and the guards.  ``"cvodes"``: SUNDIALS
        BDF with tolerances ``CVODES_TOL`` (1e-11), the reference integration for accuracy
        checks (~0.1x real time; never JIT-compiled).
    t_extra : float
        Simulated time after the end of the reference [s].
    penetration_tol : float
        Allowed penetration of any robot point [m].
    judge_margin : float
        The landing is judged this long before the end of the reference [s] (see module
        docstring); ``landed_at_end`` is the same test at the very end.
    tracker : TrackerOptions
    jit : bool
        Compile the integration steps and the compiled control laws with gcc (~2 s per
        contact mode and ~1 s per phase law on first use; needed for ~50-100x real time).
    compiled : bool
        Run the compiled controllers (:mod:`catjump_opt.track.compiled`: the same laws as
        CasADi Functions, batched by the simulator between events); ``False`` runs the
        Python ``OpenLoopController`` / ``PhaseTracker`` (the reference implementation).
    batch : int
        Steps per simulator call with a compiled controller (``RunOptions.batch``).
    warm_run : bool
        Simulate the run once untimed before the timed one (with a fresh controller object
        and disturbance; the result is identical), after building and calling once the batch
        Functions of every (phase mode, phase law) pair (:func:`~catjump_opt.track.compiled.
        warm_up`), so the realtime factor measures the simulation and not first-call costs
        (page faults of compiled code, lazily initialised Functions of the impact maps, modes
        met off the reference).  Costs one more simulation (a few ms compiled, ~0.5 s in
        CasADi's virtual machine) and the warm-up (~0.6 s without JIT).  ``False`` (the
        Monte Carlo runs of :meth:`TrackSession.monte_carlo` and :func:`run_task`, where every
        seed is a new plant and the per-run speed is not the figure): the same result, the
        realtime factor then includes those first-call costs.
    sliding : bool
        Coulomb sliding contacts in the plant (``build_robot_hybrid(sliding=True)``): a toe
        whose no-slip force or impulse leaves the friction cone slides instead of stopping
        the run with a contact paradox.  ``False`` (default): the paper's no-slip contacts,
        the model the references and their tests were made with (the synthetic landing's
        no-slip impulse lies outside the cone, so it slides with ``True``).
    """

    control_dt: float = 1e-3
    max_step: float | None = None
    t_extra: float = 0.0
    penetration_tol: float = 2e-3
    judge_margin: float = 0.005
    tracker: TrackerOptions = field(default_factory=TrackerOptions)
    jit: bool = False
    compiled: bool = True
    batch: int = 100
    warm_run: bool = True
    integrator: str = "rosw"
    jit_flags: tuple = ("-O3", "-march=native")
    n_projection_iter: int = 1
    substeps: int | None = None
    sliding: bool = False

    def __post_init__(self) -> None:
        if self.integrator not in DEFAULT_STEP:
            raise ConfigError("integrator", f"expected one of {tuple(DEFAULT_STEP)}, "
                              f"got {self.integrator!r}")
        if self.substeps is not None and (isinstance(self.substeps, bool)
                                          or not isinstance(self.substeps, int)
                                          or self.substeps < 1):
            raise ConfigError("substeps", f"must be an integer >= 1, got {self.substeps!r}")
        for k in ("control_dt", "max_step", "penetration_tol"):
            v = getattr(self, k)
            if v is None and k == "max_step":
                continue
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(k, f"must be a finite number > 0, got {v!r}")
        if not (math.isfinite(self.judge_margin) and self.judge_margin >= 0):
            raise ConfigError("judge_margin", f"must be >= 0 s, got {self.judge_margin!r}")
        if not (math.isfinite(self.t_extra) and self.t_extra >= 0):
            raise ConfigError("t_extra", f"must be >= 0 s, got {self.t_extra!r}")

    @property
    def n_substeps(self) -> int:
        """Integrator sub-steps per step (``substeps``, else 1: refined by ``tol`` for rosw)."""
        return self.substeps if self.substeps is not None else 1

    @property
    def tol(self) -> float | None:
        """Adaptive sub-stepping tolerance [m, rad] (None: fixed ``n_substeps``)."""
        return DEFAULT_TOL.get(self.integrator) if self.substeps is None else None

    @property
    def step(self) -> float:
        """The integration step [s] (``max_step`` or the integrator's default)."""
        return self.max_step if self.max_step is not None else DEFAULT_STEP[self.integrator]

    def integrator_options(self) -> IntegratorOptions:
        if self.integrator == "cvodes":
            return IntegratorOptions(method="cvodes", abstol=CVODES_TOL, reltol=CVODES_TOL)
        tol = self.tol
        return IntegratorOptions(method=self.integrator, jit=self.jit, n_substeps=self.n_substeps,
                                 jit_flags=tuple(self.jit_flags), tol=tol,
                                 error_weights=(1.0,) * 12 + (0.0,) * 12 if tol else None)


@dataclass(frozen=True)
class RunMetrics:
    """What ``tracking.json`` reports for one run (plain data)."""

    seed: int
    controller: str
    landed: bool
    landed_at_end: bool
    landing_error_m: float | None
    max_tracking_error: dict[str, float | None]
    rms_tracking_error: dict[str, float | None]
    saturation_fraction: float
    criterion: float
    final_mode: str
    status: str
    events: list[tuple[float, str]]
    max_penetration_m: float
    realtime_factor: float
    wall_time_s: float
    mass_factors: list[list[float]]
    error: str | None = None
    build_time_s: float = 0.0
    compiled: bool = False
    t_reached: float = 0.0
    cpu_time_s: float = 0.0
    cpu_realtime_factor: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class TrackRun:
    """A finished run: metrics, the raw simulation and the controller object."""

    metrics: RunMetrics
    result: SimResult | None
    controller: Any
    hybrid: RobotHybrid


def points_function(reference: Reference) -> ca.Function:
    """``q (12) -> points (2 x n)`` of the robot (link lengths of the nominal model)."""
    q = ca.SX.sym("q", 12)
    return ca.Function("points", [q], [robot_points(q, reference.params)])


def max_penetration(result: SimResult, reference: Reference, points: ca.Function) -> float:
    """Largest penetration [m] of any robot point into the floor or the block, over the run."""
    env = reference.env
    worst = 0.0
    P = np.array(points.map(result.x.shape[0])(result.x[:, :12].T))
    n_pts = P.shape[1] // result.x.shape[0]
    P = P.reshape(2, result.x.shape[0], n_pts, order="F")
    X, Y = P[0], P[1]
    worst = max(worst, float(np.max(env.floor_y - Y, initial=0.0)))
    inside = np.minimum(env.wall_x - X, env.roof_y - Y)
    worst = max(worst, float(np.max(inside, initial=0.0)))
    return worst


def tracking_criterion(phase_errors: dict, weights: np.ndarray | None = None) -> float:
    """Mean squared view-position error [rad² or m²] over all controller calls of a run."""
    tot, cnt = 0.0, 0
    for v in phase_errors.values():
        dx = v["dx"]
        if dx.shape[0]:
            n = dx.shape[1] // 2
            tot += float(np.sum(dx[:, :n] ** 2))
            cnt += dx.shape[0]
    return tot / max(cnt, 1)


def make_simulator(reference: Reference, plant: PlantSpec, settings: RunSettings):
    """``(RobotHybrid, Simulator)`` of the plant (reuse across trials on the same plant)."""
    hy = build_robot_hybrid(plant.params(reference.params), reference.env,
                            n_projection_iter=settings.n_projection_iter,
                            sliding=settings.sliding)
    sim = Simulator(hy.system, settings.integrator_options())
    return hy, sim


def make_controller(reference: Reference, controller: str, plant: PlantSpec,
                    policy: TVLQRPolicy | None, settings: RunSettings, laws=None):
    """The run-time controller object of one run (compiled or Python, see ``RunSettings``).

    ``laws``: compiled laws of this reference and policy to reuse
    (:func:`catjump_opt.track.compiled.build_tracker_laws` / ``open_loop_law``).
    """
    noise = SensorNoise(plant.noise, seed=plant.seed)
    pol = policy if controller != "feedforward" else None
    if not settings.compiled:
        if controller == "open-loop":
            return OpenLoopController(reference)
        return PhaseTracker(reference, pol, settings.tracker, noise)
    from catjump_opt.track.compiled import CompiledOpenLoop, CompiledTracker

    if controller == "open-loop":
        return CompiledOpenLoop(reference, laws)
    return CompiledTracker(reference, pol, settings.tracker, noise, laws=laws,
                           jit=settings.jit)


def run_tracking(reference: Reference, controller: str, plant: PlantSpec,
                 policy: TVLQRPolicy | None = None, settings: RunSettings | None = None,
                 simulator: tuple[RobotHybrid, Simulator] | None = None,
                 laws=None) -> TrackRun:
    """Simulate one jump under ``controller`` on the plant of ``plant``.

    Parameters
    ----------
    reference : Reference
        The motion to follow (its torques are the feed-forward).
    controller : {"open-loop", "feedforward", "tvlqr", "ilc"}
        ``open-loop``: reference torques by the clock; ``feedforward``: by the detected
        phase, no feedback; ``tvlqr``/``ilc``: phase-indexed feed-forward + TVLQR feedback
        (``ilc`` differs only in the feed-forward the caller put in ``reference``).
    plant : PlantSpec
    policy : TVLQRPolicy
        Needed for ``tvlqr`` and ``ilc``.
    settings : RunSettings
    simulator : (RobotHybrid, Simulator), optional
        Reuse compiled steppers (same plant!).
    laws : optional
        Compiled laws to reuse (see :func:`make_controller`).

    Returns
    -------
    TrackRun
        A simulation failure (``SimulationError``) is reported in ``metrics.error`` with
        ``landed = False``, never raised.  ``metrics.realtime_factor`` is simulated time over
        the wall time of the simulation itself; the one-off construction (steppers, JIT,
        compiled laws and their batch Functions for the reference's modes) is
        ``metrics.build_time_s``.  A failed run's factor uses the time it reached.
        ``cpu_realtime_factor`` is the same with this process's CPU time (it does not grow
        when other jobs share the cores).
    """
    if controller not in CONTROLLERS:
        raise ConfigError("controller", f"expected one of {CONTROLLERS}, got {controller!r}")
    settings = settings or RunSettings()
    if controller in ("tvlqr", "ilc") and policy is None:
        raise ConfigError("controller", f"{controller!r} needs a TVLQR policy")
    build0 = time.perf_counter()
    hy, sim = simulator or make_simulator(reference, plant, settings)
    ctrl = make_controller(reference, controller, plant, policy, settings, laws)
    ctrl_laws = getattr(ctrl, "laws", None) if laws is None else laws
    if ctrl_laws is None and hasattr(ctrl, "law"):
        ctrl_laws = ctrl.law
    for ph in reference.phases:
        sim.runtime(ph.label)
    if settings.compiled and settings.warm_run:
        from catjump_opt.track.compiled import warm_up

        warm_up(sim, ctrl, reference, settings.batch, settings.step)
    t_end = reference.t_end + settings.t_extra
    options = RunOptions(max_step=settings.step, batch=settings.batch)
    schedule = ControlSchedule.continuous(settings.control_dt)
    if settings.warm_run:
        try:
            sim.run(reference.x0, reference.phases[0].label, (0.0, t_end),
                    make_controller(reference, controller, plant, policy, settings, ctrl_laws),
                    schedule, plant.disturbance_signal(t_end + 1.0), options=options)
        except SimulationError:
            pass
    build = time.perf_counter() - build0
    dist = plant.disturbance_signal(t_end + 1.0)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    error = None
    res = None
    try:
        res = sim.run(reference.x0, reference.phases[0].label, (0.0, t_end), ctrl, schedule,
                      dist, options=options)
    except SimulationError as e:
        error = str(e)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    metrics = evaluate(reference, controller, plant, res, ctrl, wall, error,
                       penetration_tol=settings.penetration_tol,
                       judge_margin=settings.judge_margin)
    metrics = replace(metrics, build_time_s=build, compiled=settings.compiled, cpu_time_s=cpu,
                      cpu_realtime_factor=metrics.t_reached / cpu if cpu > 0 else 0.0)
    return TrackRun(metrics, res, ctrl, hy)


def evaluate(reference: Reference, controller: str, plant: PlantSpec, res: SimResult | None,
             ctrl, wall: float, error: str | None,
             points: ca.Function | None = None, penetration_tol: float = 2e-3,
             judge_margin: float = 0.005) -> RunMetrics:
    """Metrics of a run (see the module docstring for ``landed``)."""
    last = reference.phases[-1]
    pe = ctrl.phase_errors() if hasattr(ctrl, "phase_errors") else {}
    max_err: dict[str, float | None] = {}
    rms_err: dict[str, float | None] = {}
    for ph in reference.phases:
        v = pe.get(ph.name)
        if v is None or v["dx"].shape[0] == 0:
            max_err[ph.name] = rms_err[ph.name] = None
            continue
        dq = v["dx"][:, : ph.n]
        max_err[ph.name] = float(np.max(np.abs(dq)))
        rms_err[ph.name] = float(np.sqrt(np.mean(dq**2)))
    if not hasattr(ctrl, "phase_errors") and res is not None:  # open loop
        max_err, rms_err = _clock_errors(reference, res)
    t_reached = (float(res.t[-1] - res.t[0]) if res is not None
                 else float(getattr(ctrl, "t_last", 0.0) or 0.0))
    landed = landed_end = False
    landing_error, pen, final_mode, status, events = None, math.nan, "", "error", []
    if res is not None:
        points = points or points_function(reference)
        t_judge = reference.t_end - judge_margin
        i_judge = int(np.searchsorted(res.t, t_judge, side="right")) - 1
        pen_judge = max_penetration(_head(res, i_judge + 1), reference, points)
        pen = max_penetration(res, reference, points)
        final_mode, status = res.mode[-1], res.status
        events = [(float(e.t), e.name) for e in res.events]
        chain, surface = last.mode.contacts[0] if last.mode.contacts else (None, None)
        touch = [e for e in res.events
                 if e.kind == "touchdown" and chain is not None
                 and e.name.startswith(f"touchdown:{chain}:")
                 and contact_label(e.mode_after) == last.mode.label]
        if touch:
            e = touch[-1]
            o = CHAIN_OFFSET[chain]
            landing_error = float(np.linalg.norm(e.x_minus[o: o + 2] - last.anchor))
        ok = res.status == "t_final"
        landed = (ok and any(e.t <= t_judge for e in touch) and i_judge >= 0
                  and contact_label(res.mode[i_judge]) == last.label
                  and pen_judge <= penetration_tol)
        landed_end = (ok and bool(touch) and contact_label(final_mode) == last.label
                      and pen <= penetration_tol)
    return RunMetrics(
        seed=int(plant.seed), controller=controller, landed=landed, landed_at_end=landed_end,
        landing_error_m=landing_error, max_tracking_error=max_err, rms_tracking_error=rms_err,
        saturation_fraction=float(ctrl.saturation_fraction),
        criterion=tracking_criterion(pe) if pe else math.nan,
        final_mode=final_mode, status=status, events=events,
        max_penetration_m=float(pen),
        realtime_factor=t_reached / wall if wall > 0 else 0.0,
        wall_time_s=wall, mass_factors=plant.mass_factors().tolist(), error=error,
        t_reached=t_reached)


def _head(res: SimResult, n: int) -> SimResult:
    n = max(n, 1)
    return replace(res, t=res.t[:n], x=res.x[:n], u=res.u[:n], mode=res.mode[:n])


def _clock_errors(reference: Reference, res: SimResult):
    """Open loop: view-position errors against the reference at the same clock time."""
    max_err, rms_err = {}, {}
    for ph in reference.phases:
        sel = (res.t >= ph.t_start) & (res.t <= ph.t_start + ph.duration)
        vm = reference.maps[ph.view.name]
        errs = []
        for i in np.nonzero(sel)[0]:
            xv, _ = vm(res.x[i, :12], res.x[i, 12:])
            _, xr, _ = ph.at(res.t[i] - ph.t_start)
            errs.append(xv[: ph.n] - xr[: ph.n])
        if errs:
            e = np.array(errs)
            max_err[ph.name] = float(np.max(np.abs(e)))
            rms_err[ph.name] = float(np.sqrt(np.mean(e**2)))
        else:
            max_err[ph.name] = rms_err[ph.name] = None
    return max_err, rms_err
