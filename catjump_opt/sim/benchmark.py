"""Speed of the robot simulation with a controller in the loop.

:func:`robot_speed_benchmark`: double stance on the floor in a crouched posture, static
(least-squares) torques plus a joint PD toward a posture offset by 0.1 rad, ``duration``
seconds at ``rate_hz`` ZOH.  The figure of merit is simulated seconds per wall-clock second.

:func:`tracking_speed`: the tracking run of ``catjump track`` (a solved run folder, its
TVLQR or open-loop controller, the nominal plant), built once and timed over repeated
in-process runs (CPU time, best and median), the figure issue 5 asks for; a single run (what
``catjump track`` prints) varies by 2x on a shared machine.  ``python -m
catjump_opt.sim.benchmark RUN_DIR [--start-phase P] [--controller C] [--runs N]`` prints it.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from catjump_opt.model.coordinates import build_view
from catjump_opt.params import RobotParams
from catjump_opt.sim.control import CompiledController, ControlSchedule
from catjump_opt.sim.hybrid import RunOptions, Simulator
from catjump_opt.sim.integrators import IntegratorOptions
from catjump_opt.sim.robot import RobotHybrid, build_robot_hybrid

#: Indices in q of the motorised joints.
JOINTS = (3, 4, 5, 9, 10, 11)
MODE = "F:floor+R:floor"


@dataclass(frozen=True)
class SpeedReport:
    """Outcome of :func:`robot_speed_benchmark`.

    Attributes
    ----------
    method : str
        Integrator.
    jit : bool
        Whether the step Function was JIT-compiled.
    compiled : bool
        Whether the controller was a CasADi Function (batched periods).
    duration : float
        Simulated time [s].
    wall_time : float
        Wall-clock time of the run, excluding the one-off build/compile [s].
    build_time : float
        Wall-clock time of building the steppers (and compiling, with JIT) [s].
    realtime_factor : float
        ``duration / wall_time``.
    cpu_time : float
        CPU time of this process during the run [s] (``time.process_time``); unlike the wall
        time it does not grow when other processes share the cores.
    cpu_realtime_factor : float
        ``duration / cpu_time``.
    n_steps : int
        Accepted steps.
    n_events : int
        Events (none expected in this scenario).
    max_drift : float
        Largest constraint drift over the run [m, m/s].
    """

    method: str
    jit: bool
    compiled: bool
    duration: float
    wall_time: float
    build_time: float
    realtime_factor: float
    cpu_time: float
    cpu_realtime_factor: float
    n_steps: int
    n_events: int
    max_drift: float


def standing_state(hy: RobotHybrid) -> np.ndarray:
    """A crouched double-stance state at rest on the floor (24,)."""
    view = build_view("minimal", hy.params)
    qm = np.array([0.3, 0.0, np.pi, -1.2, 1.6, -1.0, 1.2, -1.6, 1.0])
    q, _ = view.state_to_redundant(qm, np.zeros(9))
    qm[1] -= float(np.array(q).ravel()[7]) - hy.env.floor_y
    q, dq = view.state_to_redundant(qm, np.zeros(9))
    return hy.consistent_state(hy.state(np.array(q).ravel(), np.array(dq).ravel()), MODE)


def static_torques(hy: RobotHybrid, x: np.ndarray, mode: str = MODE) -> np.ndarray:
    """Least-norm torques (6,) [N·m] holding ``x`` at rest in ``mode``: ``G = B tau - J^T lam``."""
    m = hy.model
    q = x[:12]
    J = np.vstack([np.array(m.Jb(q)), m.contact_jacobian(hy.contact_mode(mode))])
    A = np.hstack([m.B, -J.T])
    return np.linalg.lstsq(A, np.array(m.G(q)).ravel(), rcond=None)[0][:6]


def robot_speed_benchmark(duration: float = 1.0, rate_hz: float = 1000.0,
                          method: str = "rk4", jit: bool = True,
                          params: RobotParams | None = None,
                          jit_dir: str | None = None, compiled: bool = False,
                          batch: int = 100) -> SpeedReport:
    """Run the PD-in-the-loop scenario and time it (see module docstring).

    ``jit_dir``: parent folder of the JIT build folders (default: the system temp folder).
    ``compiled=True`` gives the same PD as a :class:`CompiledController`, so the simulator
    integrates ``batch`` periods per call.
    """
    hy = build_robot_hybrid(params or RobotParams())
    x0 = standing_state(hy)
    tau0 = static_torques(hy, x0)
    idx = list(JOINTS)
    ref = x0[idx] + 0.1 * np.array([1, -1, 1, -1, 1, -1])

    def pd(t: float, x: np.ndarray, mode: str) -> np.ndarray:
        return tau0 + 5.0 * (ref - x[idx]) - 0.2 * x[[i + 12 for i in idx]]

    controller = pd
    if compiled:
        t_s = ca.SX.sym("t")
        x_s = ca.SX.sym("x", 24)
        u_s = (ca.DM(tau0) + 5.0 * (ca.DM(ref) - x_s[idx])
               - 0.2 * x_s[[i + 12 for i in idx]])
        controller = CompiledController(ca.Function("pd", [t_s, x_s], [u_s]))
    sim = Simulator(hy.system, IntegratorOptions(method=method, jit=jit, jit_dir=jit_dir))
    schedule = ControlSchedule.zoh(rate_hz)
    opts = RunOptions(batch=batch)
    t0 = time.perf_counter()
    sim.runtime(MODE)
    if compiled:  # build the batch Functions (one per batch length used) outside the timed run
        sim.run(x0, MODE, (0.0, duration), controller, schedule, options=opts)
    build = time.perf_counter() - t0
    c0 = time.process_time()
    res = sim.run(x0, MODE, (0.0, duration), controller, schedule, options=opts)
    cpu = time.process_time() - c0
    drift = max(max(hy.drift(x, m)) for x, m in zip(res.x, res.mode, strict=True))
    return SpeedReport(method, jit, compiled, duration, res.wall_time, build,
                       res.realtime_factor, cpu, duration / max(cpu, 1e-12),
                       res.n_steps, len(res.events), drift)


@dataclass(frozen=True)
class TrackingSpeed:
    """Outcome of :func:`tracking_speed`.

    Attributes
    ----------
    simulated : float
        Simulated time of one run [s].
    cpu_times : tuple of float
        CPU time of each timed run [s] (``time.process_time``), in order.
    n_periods : int
        Accepted steps (control periods) of a run.
    n_calls : int
        Simulator calls (batches and single steps) of a run.
    n_events : int
        Events of a run.
    build_time : float
        Building, compiling and the first (warm) runs [s], not in the figures.
    """

    simulated: float
    cpu_times: tuple
    n_periods: int
    n_calls: int
    n_events: int
    build_time: float

    @property
    def best(self) -> float:
        """Best CPU-time realtime factor (simulated over the shortest CPU time)."""
        return self.simulated / min(self.cpu_times)

    @property
    def median(self) -> float:
        """Median CPU-time realtime factor (simulated over the median CPU time)."""
        return self.simulated / statistics.median(self.cpu_times)


def tracking_speed(run_dir, start_phase: str | None = None, controller: str = "tvlqr",
                   runs: int = 20, settings=None) -> TrackingSpeed:
    """Time ``runs`` nominal tracking runs of ``run_dir`` in this process (see module
    docstring); ``settings`` (a ``track.runner.RunSettings``) defaults to JIT on, as
    ``catjump track`` runs.  Each run has a fresh controller object and the run options of
    ``track.runner.run_tracking``."""
    from catjump_opt.errors import ConfigError
    from catjump_opt.track.plant import PlantSpec
    from catjump_opt.track.runner import (
        RunSettings,
        make_controller,
        make_simulator,
        run_tracking,
    )
    from catjump_opt.track.session import TrackSession

    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ConfigError("runs", f"must be an integer >= 1, got {runs!r}")
    build0 = time.perf_counter()
    session = TrackSession.load(run_dir, settings=settings or RunSettings(jit=True),
                                start_phase=start_phase)
    st, ref, plant = session.settings, session.reference, PlantSpec()
    hy, sim = make_simulator(ref, plant, st)
    laws = session.laws(controller)
    run_tracking(ref, controller, plant, session.policy, st, (hy, sim), laws=laws)
    build = time.perf_counter() - build0
    options = RunOptions(max_step=st.step, batch=st.batch)
    schedule = ControlSchedule.continuous(st.control_dt)
    cpu, res = [], None
    for _ in range(runs):
        ctrl = make_controller(ref, controller, plant, session.policy, st, laws)
        dist = plant.disturbance_signal(ref.t_end + 1.0)
        c0 = time.process_time()
        res = sim.run(ref.x0, ref.phases[0].label, (0.0, ref.t_end), ctrl, schedule, dist,
                      options=options)
        cpu.append(time.process_time() - c0)
    return TrackingSpeed(float(res.t[-1] - res.t[0]), tuple(cpu), res.n_steps, res.n_calls,
                         len(res.events), build)


def main(argv: list[str] | None = None) -> int:
    """``python -m catjump_opt.sim.benchmark RUN_DIR ...``: print :func:`tracking_speed`."""
    ap = argparse.ArgumentParser(prog="python -m catjump_opt.sim.benchmark",
                                 description="CPU-time realtime factor of repeated tracking "
                                 "runs (best and median)")
    ap.add_argument("run_dir")
    ap.add_argument("--start-phase", default=None)
    ap.add_argument("--controller", default="tvlqr", choices=("tvlqr", "open-loop"))
    ap.add_argument("--runs", type=int, default=20)
    a = ap.parse_args(argv)
    r = tracking_speed(a.run_dir, a.start_phase, a.controller, a.runs)
    print(f"{a.run_dir} from {a.start_phase or 'the start'}, {a.controller}: simulated "
          f"{r.simulated:.4f} s, {r.n_periods} periods, {r.n_events} events, {r.n_calls} "
          f"simulator calls; CPU-time realtime factor best x{r.best:.1f}, median "
          f"x{r.median:.1f} over {len(r.cpu_times)} runs (build {r.build_time:.1f} s, "
          "not counted)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
