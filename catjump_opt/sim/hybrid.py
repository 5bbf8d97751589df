"""The generic hybrid simulation engine.

:class:`Simulator` compiles one :class:`~catjump_opt.sim.integrators.Stepper` per mode (lazily,
once) and :meth:`Simulator.run` integrates step by step:

1. The step ends at the earliest of: the final time, the next control sample (ZOH) or the
   internal step (continuous), ``max_step``, the next disturbance switch.
2. One CasADi call integrates the step (``u`` held) and returns the guards at its end.
3. A guard whose sign changed in its direction is located by regula falsi (Anderson-Bjorck,
   bisection safeguard) on the step
   re-integrated from its start (:mod:`catjump_opt.sim.events`) to ``event_tol`` seconds; the
   earliest located guard wins; its reset is applied and the mode switched.
4. Otherwise the mode's projection (if any) is applied and the step accepted.
5. Non-finite states, states above ``max_state_norm``, integrator failures and more than
   ``max_events`` events raise :class:`~catjump_opt.errors.SimulationError` naming the time
   and the mode.

A crossing is only seen if the guard has opposite signs at the two ends of a step: a guard
that crosses twice inside one step is missed, so ``max_step`` must be short compared with the
fastest guard oscillation.  Events closer together than ``event_tol`` are handled one at a time
and the later one may be missed if its guard is already past zero after the first reset.
"""

from __future__ import annotations

import bisect
import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.errors import ConfigError, SimulationError
from catjump_opt.sim.control import (
    CompiledController,
    Controller,
    ControlSchedule,
    SwitchedController,
    zero_controller,
)
from catjump_opt.sim.disturbance import NoDisturbance
from catjump_opt.sim.events import armed_mask, crossed_any, locate_root, scan_batch
from catjump_opt.sim.integrators import FastCall, IntegratorOptions, Stepper, stack_guards
from catjump_opt.sim.result import SimEvent, SimResult
from catjump_opt.sim.system import Guard, HybridSystem, Mode, Reset

#: A user stop condition ``(t, x, mode) -> bool``, checked after each accepted step.
StopCondition = Callable[[float, np.ndarray, str], bool]


@dataclass(frozen=True)
class RunOptions:
    """Numerical options of one run.

    Parameters
    ----------
    max_step : float or None
        Longest integration step [s]; ``None`` uses the control period.
    event_tol : float
        Width of the final event bracket [s].
    max_events : int
        Refuse (Zeno) runs with more events than this.
    batch : int
        With a :class:`~catjump_opt.sim.control.CompiledController` and a ZOH schedule, integrate
        up to this many control periods per CasADi call (0 disables).  The result is the same
        as period-by-period stepping: the batch is scanned for the first period with a guard
        crossing (or a bad state) and that period is redone by the ordinary path.  Not used
        with ``stop_when`` callables or when a disturbance switches between control samples.
    guard_zero_tol : float
        Re-arming hysteresis: a guard whose value is within this of zero when a mode is entered
        (e.g. the gap of a toe that has just lifted off) is disarmed: it fires only once it has
        gone past ``-guard_zero_tol`` (direction -1; ``+tol`` for +1) - a genuine crossing that
        started on the surface - and is re-armed (normal zero crossing) once it has left zero by
        more than this on its untriggered side.  Prevents spurious zero-velocity re-contacts
        without hiding a toe that sinks into a surface right after a lift-off.
    max_state_norm : float
        A state with a larger Euclidean norm counts as diverged.
    """

    max_step: float | None = None
    event_tol: float = 1e-10
    max_events: int = 10000
    max_state_norm: float = 1e8
    guard_zero_tol: float = 1e-10
    batch: int = 100

    def __post_init__(self) -> None:
        if self.max_step is not None and not (self.max_step > 0 and math.isfinite(self.max_step)):
            raise ConfigError("sim.max_step", f"must be > 0 s, got {self.max_step!r}")
        if not (0 < self.event_tol < 1e-3):
            raise ConfigError("sim.event_tol", f"must lie in (0, 1e-3) s, got {self.event_tol!r}")
        if self.max_events < 1:
            raise ConfigError("sim.max_events", "must be >= 1")
        if not self.max_state_norm > 0:
            raise ConfigError("sim.max_state_norm", "must be > 0")
        if isinstance(self.batch, bool) or not isinstance(self.batch, int) or self.batch < 0:
            raise ConfigError("sim.batch", f"must be an integer >= 0, got {self.batch!r}")


class _ModeRuntime:
    """Compiled pieces of one mode (stepper, stacked guards, directions)."""

    def __init__(self, mode: Mode, extra: tuple[Guard, ...], nx: int, nu: int,
                 options: IntegratorOptions):
        self.mode = mode
        self.guards = tuple(mode.guards) + extra
        self.directions = np.array([g.direction for g in self.guards], dtype=int)
        self.direction_list = [g.direction for g in self.guards]
        stacked = stack_guards(self.guards, nx, nu, mode.name)
        self.python_guards = bool(self.guards) and stacked is None
        proj = mode.project if isinstance(mode.project, ca.Function) else None
        self.stepper = Stepper(mode.dynamics, stacked, options, mode.name, proj, mode.stiff)
        self.python_project = mode.project is not None and proj is None
        try:  # the projection after resets, without DM conversions
            self.fast_project = FastCall(proj) if proj is not None else None
        except ValueError:  # pragma: no cover - sparse outputs
            self.fast_project = None
        # the fused schemes' step of length 0 is the projection, in the (compiled) step;
        # with JIT the projection is compiled on its own (a fraction of a step's cost)
        self.zero_step_projects = proj is not None and options.method in ("rk4", "rosw")
        if self.zero_step_projects and options.jit and self.stepper.fast_project is not None:
            self.fast_project, self.zero_step_projects = self.stepper.fast_project, False
        self.u_zero = np.zeros(nu)

    def guard_values(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        if self.python_guards:
            return np.array([float(g.fn(x, u)) for g in self.guards])
        return self.stepper.guards(x, u)

    def step(self, x: np.ndarray, u: np.ndarray,
             h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xf, g0, g1 = self.stepper.step(x, u, h)
        if self.python_guards:
            g0, g1 = self.guard_values(x, u), self.guard_values(xf, u)
        return xf, g0, g1


class Simulator:
    """Simulates a :class:`HybridSystem`; compiled steppers are reused across runs.

    Parameters
    ----------
    system : HybridSystem
    integrator : IntegratorOptions
        Scheme used in every mode.
    stop_guards : sequence of Guard
        Extra guards watched in every mode; they are terminal (located like any event, the
        run stops at the crossing).
    """

    def __init__(self, system: HybridSystem, integrator: IntegratorOptions | None = None,
                 stop_guards: Sequence[Guard] = ()):
        self.system = system
        self.integrator = integrator or IntegratorOptions()
        self.stop_guards = tuple(
            Guard(g.name, g.fn, g.direction, None, None, True,
                  g.kind if g.kind != "event" else "stop", g.fire_on_entry)
            for g in stop_guards
        )
        self._runtime: dict[str, _ModeRuntime] = {}

    def runtime(self, name: str) -> _ModeRuntime:
        if name not in self._runtime:
            self._runtime[name] = _ModeRuntime(self.system.mode(name), self.stop_guards,
                                               self.system.nx, self.system.nu, self.integrator)
        return self._runtime[name]

    def run(
        self,
        x0: np.ndarray,
        mode: str,
        t_span: tuple[float, float],
        controller: Controller | None = None,
        schedule: ControlSchedule | None = None,
        disturbance=None,
        stop_when: Sequence[StopCondition] = (),
        options: RunOptions | None = None,
    ) -> SimResult:
        """Simulate from ``(t_span[0], x0, mode)`` to ``t_span[1]`` or a stop.

        Parameters
        ----------
        x0 : array (nx,)
            Initial state (projected by the initial mode's projection, if any).
        mode : str
            Initial mode.
        t_span : (float, float)
            Start and final time [s].
        controller : callable or None
            ``(t, x, mode) -> u (nu,)``; ``None`` gives ``u = 0``.
        schedule : ControlSchedule or None
            ZOH or continuous (default ``continuous(1e-3)``).
        disturbance : object or None
            ``d(t) -> (nu,)`` with ``breakpoints(t0, tf)``, added to ``u``.
        stop_when : sequence of callables
            ``(t, x, mode) -> bool``; checked after every accepted step (resolution: one
            step; use ``stop_guards`` for a located stop).
        options : RunOptions or None

        Returns
        -------
        SimResult
        """
        wall0 = time.perf_counter()
        sys_ = self.system
        nx, nu = sys_.nx, sys_.nu
        opts = options or RunOptions()
        schedule = schedule or ControlSchedule()
        controller = controller or zero_controller(nu)
        disturbance = disturbance or NoDisturbance(nu)
        t0, tf = (float(t_span[0]), float(t_span[1]))
        if not (math.isfinite(t0) and math.isfinite(tf) and tf > t0):
            raise ConfigError("t_span", f"need finite t0 < tf, got {t_span!r}")
        x = np.array(x0, dtype=float).reshape(-1)  # a copy
        if x.size != nx:
            raise ConfigError("x0", f"expected {nx} elements, got {x.size}")
        rt = self.runtime(mode)
        self._check_state(x, t0, mode, opts)
        if rt.mode.project is not None:
            x = self._project(rt, x, t0)
        max_step = opts.max_step or schedule.period
        if schedule.kind == "continuous":
            max_step = min(max_step, schedule.period)
        breaks = np.asarray(disturbance.breakpoints(t0, tf), dtype=float)
        disturbed = not isinstance(disturbance, NoDisturbance)
        period = schedule.period
        on_grid = breaks.size == 0 or bool(np.all(np.abs(
            (breaks - t0) / period - np.round((breaks - t0) / period)) < 1e-9))
        use_batch = (opts.batch > 1
                     and isinstance(controller, (CompiledController, SwitchedController))
                     and not stop_when
                     and (schedule.kind == "continuous"
                          or (max_step >= period * (1 - 1e-12) and on_grid)))

        # samples in chunks: states and inputs as 2-D blocks (a single sample or a batch);
        # an input chunk None is one sample whose input is not known yet
        ts: list[float] = []
        xs: list[np.ndarray] = []
        us: list[np.ndarray | None] = []
        ms: list[str] = []
        events: list[SimEvent] = []

        def record(t: float, xv: np.ndarray, m: str) -> None:
            # every state passed here is a fresh array (stepper outputs are copies)
            ts.append(t)
            xs.append(xv[None, :])
            us.append(None)
            ms.append(m)

        def fill_inputs(uv: np.ndarray) -> None:
            i = len(us) - 1
            while i >= 0 and us[i] is None:
                us[i] = uv[None, :]
                i -= 1

        def control(t: float, xv: np.ndarray, m: str) -> np.ndarray:
            shown = self.runtime(m).mode.control_label or m  # Mode.control_label
            uc = np.asarray(controller(t, xv, shown), dtype=float).reshape(-1)
            if uc.size != nu or not math.isfinite(float(uc.sum())):
                raise SimulationError(
                    f"controller returned {uc!r} (need {nu} finite values) at t={t:.9g} s "
                    f"in mode {m!r}")
            return uc

        t = t0
        record(t, x, mode)
        u_ctrl = control(t, x, mode)
        fresh = True  # u_ctrl was just evaluated at t
        held = False  # u_ctrl was kept across an event (Guard.resample): one single step first
        law_called = True  # the controller was called in the current mode segment
        k_tick = 1
        g_prev: np.ndarray | None = None  # guards at the end of the previous accepted step
        armed: np.ndarray | None = None  # guards allowed to fire (see RunOptions)
        status, message = "t_final", "reached the final time"
        n_steps = n_calls = 0
        span_eps = 1e-12 * max(1.0, abs(tf))
        no_batch_at = math.nan  # start of a period the batch found an event in
        pending = None  # (t, u, d, x_end, g_start, g_end, h) of that period, from the batch
        # (x_end None: only its input is known; its step was above the error tolerance)
        tol = self.integrator.tol if self.integrator.adaptive else math.inf
        err_cap = opts.batch  # batch length cap, short right after a period above ``tol``
        err_wait = err_backoff = 0  # single steps before the next batch (repeated cuts at 0)
        late_cap = LATE_CAP_MIN  # batch cap once the controller's horizon has passed
        zero_blocks: dict[int, np.ndarray] = {}  # no-disturbance input blocks (nu, K)
        while t < tf - span_eps:
            law = None
            entry = False  # a batch from the first period of a mode segment
            if (use_batch and armed is None and g_prev is None and pending is None
                    and schedule.kind == "continuous" and t != no_batch_at and not held
                    and isinstance(controller, SwitchedController)
                    and not rt.python_guards and not rt.python_project):
                # the Python call that picks the law of the segment, then a batch that starts
                # with that same evaluation (its arming and entry tests as the single path's)
                if not fresh:
                    u_ctrl = control(t, x, rt.mode.name)
                    law_called, fresh = True, True
                law = _batch_law(controller)
                entry = law is not None
            elif (use_batch and armed is not None and g_prev is not None and t != no_batch_at
                    and not rt.python_guards and not rt.python_project and law_called):
                law = _batch_law(controller)
            n_avail = 0
            if law is not None and schedule.kind == "zoh":
                if t >= t0 + k_tick * period - span_eps:
                    n_avail = math.floor((tf - t) / period + 1e-9)
                    h_b = period
            elif law is not None and (not fresh or entry):  # continuous: steps of max_step
                # the step ends exactly as the single-step path would put them (t += h)
                limit = tf
                if breaks.size:
                    j = np.searchsorted(breaks, t + span_eps, side="right")
                    if j < breaks.size:
                        limit = min(limit, float(breaks[j]))
                h_b = max_step
                n_cap = opts.batch
                if isinstance(controller, SwitchedController):  # no longer than needed below
                    horizon = controller.batch_horizon()
                    if t < horizon < math.inf:
                        n_cap = min(n_cap, math.ceil((horizon - t) / h_b - 1e-9) + 1)
                times = _step_times(t, h_b, n_cap, limit)
                n_avail = len(times) - 1
            if n_avail >= 2 and isinstance(controller, SwitchedController):
                # stop batches a little after the next event the controller expects (the rest
                # of a batch past an event is computed for nothing)
                horizon = controller.batch_horizon()
                if t < horizon < math.inf:
                    n_avail = min(n_avail, math.ceil((horizon - t) / h_b - 1e-9) + 1)
                elif horizon <= t:  # the expected event is late: short batches, doubling
                    n_avail = min(n_avail, late_cap)
                    late_cap = min(2 * late_cap, opts.batch)
            n_avail = min(n_avail, err_cap) if err_wait == 0 else 0
            if n_avail >= 2:
                # K periods are integrated, the first n_use are candidates (the rest, past the
                # final time, a disturbance switch or the horizon, are discarded)
                K = _batch_size(n_avail, opts.batch)
                n_use = min(n_avail, K)
                fn, t_org = law
                if schedule.kind == "zoh":
                    times = [t0 + (k_tick + k) * period for k in range(n_use + 1)]
                    d_at = [t + k * period for k in range(n_use)]
                else:
                    d_at = times[:n_use]
                if disturbed:
                    D = np.zeros((nu, K))
                    D[:, :n_use] = np.array([disturbance(tk) for tk in d_at]).T
                else:  # read only (FastCall copies its inputs)
                    D = zero_blocks.get(K)
                    if D is None:
                        D = zero_blocks[K] = np.zeros((nu, K), order="F")
                ng = rt.stepper.n_guards
                try:
                    Z, U, G0, G1, *E = rt.stepper.batch(batch_law_function(fn), K)(
                        np.append(x, t - t_org), h_b, D.ravel(order="F"))
                    Z, U = Z.reshape(K, nx + 1)[:n_use], U.reshape(K, nu)[:n_use]
                    G0, G1 = G0.reshape(K, ng)[:n_use], G1.reshape(K, ng)[:n_use]
                    armed_b, g_prev_b = armed, g_prev
                    if entry:  # the single path's tests at a segment's first step
                        armed_b = armed_mask(G0[0], rt.directions, opts.guard_zero_tol)
                        g_prev_b = G0[0]  # no input jump before the first step
                    if entry and self._fires_on_entry(rt, G0[0], opts) is not None:
                        k_ok = 0
                    else:
                        k_ok = scan_batch(Z, G0, G1, g_prev_b, armed_b, rt.directions,
                                          opts.max_state_norm, opts.guard_zero_tol)
                    # periods above the error tolerance are redone (sub-divided) one by one
                    k_err = n_use if not E or E[0][:n_use].max() <= tol else \
                        _first_above(E[0][:n_use], tol)
                    k_ok = min(k_ok, k_err)
                    # errors above tol come in short runs (after the start, events): the
                    # batches after one are short and lengthen while none is met
                    err_cap = ERR_CAP_MIN if k_err < n_use else min(err_cap * 4, opts.batch)
                    # a batch that stops at its first period gave nothing: single steps for
                    # a while (1, 2, 4, ... periods while it repeats)
                    err_backoff = min(2 * err_backoff, 64) or 1 if k_err == 0 else 0
                    err_wait = err_backoff
                    computed = True
                except RuntimeError:  # redo period by period, which reports t and mode
                    k_ok, computed = 0, False
                n_calls += 1
                if k_ok < n_use:
                    no_batch_at = times[k_ok]  # handle that period by the single-step path
                    if computed and schedule.kind == "continuous":
                        # ... with the batch's values for it (the same law, input and step)
                        pending = (times[k_ok], U[k_ok].copy(), D[:, k_ok].copy(),
                                   Z[k_ok, :nx].copy(), G0[k_ok].copy(), G1[k_ok].copy(), h_b)
                        if k_ok == k_err:  # its step is redone: only the input is kept
                            pending = pending[:3] + (None, None, None, h_b)
                        if k_ok == 0 and not entry and isinstance(controller,
                                                                  SwitchedController):
                            # the law evaluation the single path takes over, reported
                            controller.record_batch(np.array(times[:1]), x[None, :].copy())
                if k_ok > 0:
                    armed, g_prev = armed_b, g_prev_b
                    fresh = False
                    if isinstance(controller, SwitchedController):
                        # the evaluations of the batch (the entry one was the Python call)
                        n_rec = k_ok + (pending is not None)
                        first = 1 if entry else 0
                        if n_rec > first:
                            controller.record_batch(
                                np.array(times[first:n_rec]),
                                np.vstack([x[None, :], Z[:n_rec - 1, :nx]])[first:])
                    fill_inputs(U[0])
                    Zx = Z[:k_ok, :nx].copy()  # rows are views of this fresh array
                    ts.extend(times[1:k_ok + 1])
                    xs.append(Zx)
                    if k_ok > 1:
                        us.append(U[1:k_ok])
                    us.append(None)
                    ms.extend([rt.mode.name] * k_ok)
                    x = Z[k_ok - 1, :nx].copy()
                    t = ts[-1]
                    g_prev = G1[k_ok - 1].copy()
                    if not armed.all():
                        armed = armed | np.logical_or.reduce(
                            armed_mask(G1[:k_ok].T, rt.directions[:, None],
                                       opts.guard_zero_tol), axis=1)
                    u_ctrl = U[k_ok - 1] - D[:, k_ok - 1]
                    if schedule.kind == "zoh":
                        k_tick += k_ok
                    n_steps += k_ok
                    continue
            u_pre = None  # the input of this step, if a batch evaluated it already
            if pending is not None and pending[0] == t and pending[3] is None:
                u_pre, d_k = pending[1], pending[2]
                u_ctrl = u_pre - d_k
                law_called, fresh = True, True
                pending = None
            if pending is not None and pending[0] == t:
                # the period a batch stopped at: its law evaluation, step and guards are known
                _, u, d_k, x1, g_start, g1, h = pending
                pending = None
                u_ctrl = u - d_k
                law_called, fresh = True, False
                t_next = t + h
                fill_inputs(u)
                self._check_state(x1, t_next, rt.mode.name, opts)
                if g1.size and not math.isfinite(float(g1.sum())):
                    raise SimulationError(f"non-finite guard value at t={t_next:.9g} s in mode "
                                          f"{rt.mode.name!r}")
                event = None
                recomputed = False
            else:
                pending = None
                recomputed = True
                if schedule.kind == "continuous" and not fresh:
                    u_ctrl = control(t, x, rt.mode.name)
                    law_called = True
                elif schedule.kind == "zoh" and t >= t0 + k_tick * schedule.period - span_eps:
                    u_ctrl = control(t, x, rt.mode.name)
                    law_called = True
                    k_tick = int(math.floor((t - t0) / schedule.period + 1e-9)) + 1
            if recomputed:
                fresh = held = False
                t_next = min(tf, t + max_step)
                if schedule.kind == "zoh":
                    t_next = min(t_next, t0 + k_tick * schedule.period)
                if breaks.size:
                    j = np.searchsorted(breaks, t + span_eps, side="right")
                    if j < breaks.size:
                        t_next = min(t_next, float(breaks[j]))
                h = t_next - t
                if u_pre is not None:
                    u = u_pre
                else:
                    u = u_ctrl + disturbance(t) if disturbed else u_ctrl
                fill_inputs(u)
                x1, g_start, g1 = self._step(rt, x, u, h, t, opts)
                n_calls += 1
                event = None
            if armed is None:  # the run starts or a mode was just entered
                armed = armed_mask(g_start, rt.directions, opts.guard_zero_tol)
                i_entry = self._fires_on_entry(rt, g_start, opts)
                if i_entry is not None:
                    event = (0.0, i_entry, x.copy())
            if armed.all():
                off, can = 0.0, armed
            else:  # a disarmed guard fires when it leaves the zero band on its triggered side
                off = np.where(armed, 0.0, -opts.guard_zero_tol * rt.directions)
                can = armed | (rt.directions != 0)
            if event is None and g_prev is not None and g_start.size:
                # an input jump at t may move an input-dependent guard across zero
                jumped = [i for i in crossed_any(g_prev + off, g_start + off, rt.direction_list)
                          if can[i]]
                if len(jumped):
                    event = (0.0, int(jumped[0]), x.copy())
            if event is None and g1.size:
                fired = [i for i in crossed_any(g_start + off, g1 + off, rt.direction_list)
                         if can[i]]
                if len(fired):
                    offs = np.broadcast_to(off, g1.shape)
                    s_best, i_best, n_loc, xe = self._locate(rt, x, u, h, g_start + offs,
                                                             g1 + offs, fired, t, opts, offs)
                    if xe is None:  # the bracket's end stayed at the full step
                        xe = x1.copy()
                    n_calls += n_loc
                    event = (s_best, i_best, xe)
            if event is not None:
                s_best, i_best, xe = event
                guard = rt.guards[i_best]
                te = t + s_best
                if rt.python_project:
                    xe = self._project(rt, xe, te)
                if s_best > 0.0:
                    record(te, xe, rt.mode.name)
                    fill_inputs(u)
                if guard.terminal:
                    events.append(SimEvent(te, guard.kind, guard.name, rt.mode.name,
                                           rt.mode.name, None, xe.copy(), xe.copy()))
                    status, message = "terminal_event", f"terminal guard {guard.name!r}"
                    t = te
                    break
                try:
                    res = guard.reset(xe, u) if guard.reset is not None else Reset(xe.copy())
                except SimulationError as e:
                    raise SimulationError(f"{e} (reset of {guard.name!r} at t={te:.9g} s in "
                                          f"mode {rt.mode.name!r})") from e
                new_mode = res.mode or guard.next_mode or rt.mode.name
                xp = np.array(res.x, dtype=float).reshape(-1)  # a copy
                self._check_state(xp, te, new_mode, opts)
                rt_new = self.runtime(new_mode)
                if rt_new.mode.project is not None:
                    xp = self._project(rt_new, xp, te)
                events.append(SimEvent(te, guard.kind, guard.name, rt.mode.name, new_mode,
                                       None if res.impulse is None
                                       else np.asarray(res.impulse, dtype=float),
                                       xe.copy(), xp.copy()))
                if len(events) > opts.max_events:
                    raise SimulationError(
                        f"more than {opts.max_events} events (Zeno behaviour?) at t={te:.9g} s "
                        f"in mode {new_mode!r}")
                keep_u = not guard.resample and (rt_new.mode.control_label or new_mode) == (
                    rt.mode.control_label or rt.mode.name)  # Guard.resample
                rt, x, t = rt_new, xp, te
                record(t, x, new_mode)
                if keep_u:
                    # the controller sees the same label: u_ctrl stays for one single step
                    # (a batch would re-evaluate the law at t)
                    fresh = held = True
                else:
                    # a SwitchedController picks its law for the new mode in a Python call
                    law_called = not isinstance(controller, SwitchedController)
                g_prev = None
                armed = None  # set from the first step's start values
                no_batch_at = math.nan  # that period is done: the new segment may batch
                late_cap = LATE_CAP_MIN
                continue
            if rt.python_project:
                x1 = self._project(rt, x1, t_next)
            x, t, g_prev = x1, t_next, g1
            if not armed.all():
                armed |= armed_mask(g1, rt.directions, opts.guard_zero_tol)
            n_steps += 1
            err_wait = max(err_wait - 1, 0)
            record(t, x, rt.mode.name)
            if any(bool(c(t, x, rt.mode.name)) for c in stop_when):
                status, message = "stop_condition", "a stop condition returned True"
                break
        fill_inputs(u_ctrl + disturbance(t))
        return SimResult(
            t=np.array(ts), x=np.vstack(xs), u=np.vstack(us), mode=tuple(ms),
            events=tuple(events), status=status, message=message, n_steps=n_steps,
            n_calls=n_calls, wall_time=time.perf_counter() - wall0,
        )

    # -- helpers ---------------------------------------------------------------------------

    @staticmethod
    def _check_state(x: np.ndarray, t: float, mode: str, opts: RunOptions) -> None:
        if float(x @ x) <= opts.max_state_norm**2:
            return  # fast path: finite (NaN compares False) and ||x||_2 bounded
        if not np.all(np.isfinite(x)):
            bad = np.flatnonzero(~np.isfinite(x)).tolist()
            raise SimulationError(f"non-finite state (components {bad}) at t={t:.9g} s "
                                  f"in mode {mode!r}")
        if np.max(np.abs(x), initial=0.0) > opts.max_state_norm or \
                float(x @ x) > opts.max_state_norm**2:
            raise SimulationError(f"state diverged (|x|_2={math.sqrt(float(x @ x)):.3g} > "
                                  f"{opts.max_state_norm:.3g}) at t={t:.9g} s in mode {mode!r}")

    def _step(self, rt: _ModeRuntime, x: np.ndarray, u: np.ndarray, h: float, t: float,
              opts: RunOptions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        try:
            x1, g0, g1 = rt.step(x, u, h)
        except RuntimeError as e:
            raise SimulationError(f"integrator failed at t={t:.9g} s (step to {t + h:.9g} s) "
                                  f"in mode {rt.mode.name!r}: {str(e).splitlines()[-1]}") from e
        self._check_state(x1, t + h, rt.mode.name, opts)
        if g1.size and not math.isfinite(float(g1.sum())):
            raise SimulationError(f"non-finite guard value at t={t + h:.9g} s in mode "
                                  f"{rt.mode.name!r}")
        return x1, g0, g1

    @staticmethod
    def _fires_on_entry(rt: _ModeRuntime, g: np.ndarray, opts: RunOptions) -> int | None:
        """The first ``fire_on_entry`` guard already past zero at a segment's start, or
        ``None``."""
        tol = opts.guard_zero_tol
        for i, (gv, d) in enumerate(zip(g.tolist(), rt.direction_list, strict=True)):
            if rt.guards[i].fire_on_entry and (d < 0 and gv < -tol or d > 0 and gv > tol):
                return i
        return None

    @staticmethod
    def _project(rt: _ModeRuntime, x: np.ndarray, t: float) -> np.ndarray:
        try:
            xp = None
            if rt.zero_step_projects:
                xp = rt.stepper.step(x, rt.u_zero, 0.0)[0]
                if not math.isfinite(float(xp.sum())):  # e.g. non-finite dynamics at x
                    xp = None
            if xp is not None:
                pass
            elif rt.fast_project is not None:
                xp = rt.fast_project(x)[0]
            elif isinstance(rt.mode.project, ca.Function):
                xp = rt.mode.project.call([ca.DM(x)])[0].full().reshape(-1)
            else:
                xp = np.asarray(rt.mode.project(x), dtype=float).reshape(-1)
        except (RuntimeError, np.linalg.LinAlgError) as e:
            raise SimulationError(f"projection failed at t={t:.9g} s in mode "
                                  f"{rt.mode.name!r}: {e}") from e
        if not np.all(np.isfinite(xp)):
            raise SimulationError(f"projection gave a non-finite state at t={t:.9g} s in mode "
                                  f"{rt.mode.name!r}")
        return xp

    def _locate(self, rt: _ModeRuntime, x: np.ndarray, u: np.ndarray, h: float,
                g0: np.ndarray, g1: np.ndarray, fired, t: float,
                opts: RunOptions, off: np.ndarray) -> tuple[float, int, int, np.ndarray | None]:
        """Earliest root among the fired guards; ``g0, g1`` already include ``off``.

        Returns ``(s, guard index, evaluations, state at s)``; the state is that of the
        evaluation at ``s`` (the step re-integrated over ``s``), ``None`` only if ``s`` is the
        full step (not re-evaluated here).
        """
        best_s, best_i, n_total = math.inf, -1, 0
        states: dict[float, np.ndarray] = {}
        for i in fired:
            def g_of_s(s: float, i: int = int(i)) -> float:
                xs, _, gs = self._step(rt, x, u, s, t, opts)
                states[s] = xs
                return float(gs[i]) + float(off[i])

            s_hi = h
            # only search below the best time found so far
            if best_s < h:
                g_at = g_of_s(best_s)
                n_total += 1
                if not (g_at <= 0 if rt.directions[i] < 0 else
                        g_at >= 0 if rt.directions[i] > 0 else np.sign(g_at) != np.sign(g0[i])):
                    continue
                s_hi, g_hi = best_s, g_at
            else:
                g_hi = float(g1[i])
            _, s_root, n = locate_root(g_of_s, 0.0, s_hi, float(g0[i]), g_hi, opts.event_tol)
            n_total += n
            if s_root < best_s:
                best_s, best_i = s_root, int(i)
        if best_i < 0:  # pragma: no cover - fired guards always bracket
            raise SimulationError(f"event location failed at t={t:.9g} s in mode "
                                  f"{rt.mode.name!r}")
        return best_s, best_i, n_total, states.get(best_s)


def _step_times(t: float, h: float, n: int, limit: float) -> list[float]:
    """``[t, t + h, (t + h) + h, ...]``: at most ``n`` steps, none past ``limit`` [s]; the same
    sequential sums as single steps ``t += h`` (``itertools.accumulate`` adds in order)."""
    times = list(itertools.accumulate(itertools.repeat(h, n), initial=t))
    return times[: bisect.bisect_right(times, limit)]


def _first_above(E: np.ndarray, tol: float) -> int:
    """Index of the first error estimate above ``tol`` (or not finite); ``E.size`` if none."""
    bad = np.flatnonzero(~(E <= tol))
    return int(bad[0]) if bad.size else int(E.size)


def batch_law_function(law: CompiledController) -> ca.Function:
    """The Function a batch evaluates for ``law``: its own (one call level less per period)
    when its input ``x`` is a column and its first output a dense column, else
    ``law.dense``."""
    return law.batch_fn


def _batch_law(controller) -> tuple[CompiledController, float] | None:
    """The compiled law a batch may use now and its clock origin, or ``None``."""
    if isinstance(controller, CompiledController):
        return controller, 0.0
    return controller.compiled_law()


#: Longest batch once the controller's expected event time (``batch_horizon``) has passed;
#: doubled per batch up to ``RunOptions.batch`` (a late event is usually near).
LATE_CAP_MIN = 8
#: Batch lengths above this are multiples of it.
BATCH_GRAIN = 4
#: Longest batch right after one cut at a period above the error tolerance (then x4 per
#: batch without such a cut, up to ``RunOptions.batch``).
ERR_CAP_MIN = 4


def _batch_size(n_avail: int, batch: int) -> int:
    """Length of the batch Function for ``n_avail`` usable periods: ``batch``; below it the
    smallest power of two >= ``n_avail`` up to 4, then the smallest multiple of 4
    (``BATCH_GRAIN``).  Few distinct lengths (their batch Functions are reused) and one call
    per stretch; the periods past ``n_avail`` (at most 3) are discarded."""
    if n_avail >= batch:
        return batch
    if n_avail <= BATCH_GRAIN:
        k = 1 << (int(n_avail - 1).bit_length())
    else:
        k = -(-n_avail // BATCH_GRAIN) * BATCH_GRAIN
    return k if k < batch else batch


def batch_lengths(batch: int) -> list[int]:
    """Every length :func:`_batch_size` can return for ``RunOptions.batch = batch``."""
    return sorted({_batch_size(n, batch) for n in range(2, batch + 1)}, reverse=True)


def simulate(system: HybridSystem, x0: np.ndarray, mode: str, t_span: tuple[float, float],
             controller: Controller | None = None, schedule: ControlSchedule | None = None,
             integrator: IntegratorOptions | None = None, disturbance=None,
             stop_guards: Sequence[Guard] = (), stop_when: Sequence[StopCondition] = (),
             options: RunOptions | None = None) -> SimResult:
    """One-shot convenience wrapper around :class:`Simulator` (see :meth:`Simulator.run`)."""
    return Simulator(system, integrator, stop_guards).run(
        x0, mode, t_span, controller, schedule, disturbance, stop_when, options)


def casadi_guard(name: str, expr_fn: Callable[[ca.SX, ca.SX], ca.SX], nx: int, nu: int,
                 **kw) -> Guard:
    """Build a :class:`Guard` from a symbolic expression ``expr_fn(x, u)`` (SX)."""
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    return Guard(name, ca.Function(f"g_{name}".replace(":", "_"), [x, u], [expr_fn(x, u)]), **kw)
