"""The compiled controllers (track/compiled.py) against the Python ones (track/controller.py).

The Python ``PhaseTracker`` / ``OpenLoopController`` are the reference implementation: the
compiled laws, batched by the simulator between events, must give the same trajectories
(to ~1e-9), the same events, and the same logs (grid indices, state errors, feedback torques,
saturation, safeguard and off-nominal counts).
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from catjump_opt.control.trial_ilc import ILCOptions
from catjump_opt.control.tvlqr import design_tvlqr
from catjump_opt.track.compiled import CompiledOpenLoop, CompiledTracker
from catjump_opt.track.controller import OpenLoopController, PhaseTracker, TrackerOptions
from catjump_opt.track.plant import PlantSpec
from catjump_opt.track.reference import load_reference
from catjump_opt.track.runner import RunSettings, run_tracking
from catjump_opt.track.session import TrackSession

PLANT = PlantSpec(mass_error=0.1, disturbance=0.3, seed=2)


def assert_same_run(a, b, tol=1e-9):
    """Two TrackRuns (Python, compiled): trajectories, events and logs."""
    ra, rb = a.result, b.result
    assert a.metrics.error is None and b.metrics.error is None
    assert [e.name for e in ra.events] == [e.name for e in rb.events]
    np.testing.assert_allclose([e.t for e in ra.events], [e.t for e in rb.events], atol=tol)
    assert ra.mode == rb.mode
    np.testing.assert_allclose(ra.t, rb.t, atol=tol)
    np.testing.assert_allclose(ra.x, rb.x, atol=tol)
    np.testing.assert_allclose(ra.u, rb.u, atol=tol)
    ma, mb = a.metrics, b.metrics
    assert ma.landed == mb.landed and ma.landed_at_end == mb.landed_at_end
    assert ma.saturation_fraction == mb.saturation_fraction
    assert a.controller.n_calls == b.controller.n_calls
    for k in ("max_tracking_error", "rms_tracking_error"):
        for ph, v in getattr(ma, k).items():
            w = getattr(mb, k)[ph]
            assert (v is None) == (w is None)
            if v is not None:
                assert abs(v - w) <= tol
    if isinstance(a.controller, PhaseTracker):
        ca_, cb = a.controller, b.controller
        assert ca_.off_nominal_calls == cb.off_nominal_calls
        assert ca_.safeguard_calls == cb.safeguard_calls
        assert [n for n, _ in ca_.switch_times] == [n for n, _ in cb.switch_times]
        np.testing.assert_allclose([t for _, t in ca_.switch_times],
                                   [t for _, t in cb.switch_times], atol=tol)
        assert ca_.log_phase == cb.log_phase
        pa, pb = ca_.phase_errors(), cb.phase_errors()
        for ph in pa:
            np.testing.assert_array_equal(pa[ph]["k"], pb[ph]["k"])
            np.testing.assert_allclose(pa[ph]["dx"], pb[ph]["dx"], atol=tol)
            np.testing.assert_allclose(pa[ph]["u_fb"], pb[ph]["u_fb"], atol=tol)


@pytest.fixture(scope="module")
def synthetic_ref(synthetic_run):
    ref = load_reference(synthetic_run)
    return ref, design_tvlqr(ref)


@pytest.mark.parametrize("controller", ["open-loop", "feedforward", "tvlqr"])
def test_compiled_equals_python_on_the_synthetic_landing(synthetic_ref, controller):
    ref, policy = synthetic_ref
    runs = {c: run_tracking(ref, controller, PLANT, policy, RunSettings(compiled=c))
            for c in (False, True)}
    want = (OpenLoopController, CompiledOpenLoop) if controller == "open-loop" else \
        (PhaseTracker, CompiledTracker)
    assert isinstance(runs[False].controller, want[0])
    assert isinstance(runs[True].controller, want[1])
    assert runs[True].result.n_calls < runs[False].result.n_calls / 3  # batched
    assert_same_run(runs[False], runs[True])
    assert runs[True].metrics.landed


def test_compiled_safeguard_and_saturation_equal_python(synthetic_ref):
    # a torque limit below the reference torques and a high normal-force floor: the landing
    # is saturated part of the time and the safeguard acts
    ref, policy = synthetic_ref
    tau = 0.85 * max(float(np.abs(p.u).max()) for p in ref.phases)
    ref = dataclasses.replace(ref, tau_max=tau)
    opts = TrackerOptions(min_normal_force=20.0)
    runs = {c: run_tracking(ref, "tvlqr", PLANT, policy, RunSettings(compiled=c, tracker=opts))
            for c in (False, True)}
    py = runs[False].controller
    assert 0 < py.saturation_fraction < 1
    assert py.safeguard_calls > 0
    assert_same_run(runs[False], runs[True])


def test_compiled_with_sensor_noise_equals_python(synthetic_ref):
    # noise is drawn in Python per call: the compiled tracker does not batch then, and draws
    # the same sequence
    ref, policy = synthetic_ref
    plant = dataclasses.replace(PLANT, noise=1e-3)
    runs = {c: run_tracking(ref, "tvlqr", plant, policy, RunSettings(compiled=c))
            for c in (False, True)}
    assert_same_run(runs[False], runs[True])


def test_compiled_ilc_equals_python_ilc(synthetic_run):
    hist = {}
    for c in (False, True):
        s = TrackSession.load(synthetic_run, settings=RunSettings(compiled=c))
        hist[c], last = s.ilc(PLANT, ILCOptions(trials=3))
    np.testing.assert_allclose(hist[True].criterion, hist[False].criterion, rtol=1e-7)
    assert hist[True].criterion[-1] < hist[True].criterion[0]
    # single runs agree to ~1e-12; over the trials the learning update amplifies round-off
    # (event times differ by ~1e-16 s) to a few 1e-9 N·m with the 1 ms Rosenbrock-W steps
    for ph, u in hist[False].feedforward.items():
        np.testing.assert_allclose(hist[True].feedforward[ph], u, atol=1e-8)


def test_track_cli_compiled_and_python_controller(synthetic_run, tmp_path):
    out = {}
    for flag in ([], ["--python-controller"]):
        d = tmp_path / ("py" if flag else "compiled")
        p = subprocess.run([sys.executable, "-m", "catjump_opt.cli", "track", str(synthetic_run),
                            "--controller", "tvlqr", "--out", str(d), "--no-plots", "--no-jit",
                            *flag], capture_output=True, text=True, check=True)
        assert "realtime factor" in p.stdout
        out[bool(flag)] = json.loads((d / "tracking.json").read_text())
    assert out[False]["compiled"] is True and out[True]["compiled"] is False
    for rep in out.values():
        assert rep["realtime_factor"] > 0
        assert rep["runs"][0]["realtime_factor"] == rep["realtime_factor"]
    a, b = out[True]["runs"][0], out[False]["runs"][0]
    assert a["landed"] == b["landed"]
    assert abs(a["landing_error_m"] - b["landing_error_m"]) < 1e-9


@pytest.mark.slow
def test_compiled_equals_python_from_the_kick_of_a_solved_jump(tmp_path_factory):
    """A real solve of problems/wall_roof_jump.toml, followed from the wall kick (stance on
    the wall -> lift-off -> flight -> roof impact -> landing) on the perturbed plant (masses,
    disturbance; the nominal plant runs the same code with other parameters)."""
    from pathlib import Path

    from catjump_opt.cli import main

    run = tmp_path_factory.mktemp("solved") / "run"
    config = Path(__file__).resolve().parents[2] / "problems" / "wall_roof_jump.toml"
    main(["solve", str(config), "--out", str(run), "--no-plots", "--quiet"])
    assert (run / "trajectory.csv").exists()
    ref = load_reference(run, start_phase="kick")
    policy = design_tvlqr(ref)
    for controller in ("open-loop", "tvlqr"):
        runs = {c: run_tracking(ref, controller, PLANT, policy, RunSettings(compiled=c))
                for c in (False, True)}
        assert len(runs[False].result.events) >= 2  # lift-off and touchdown
        assert_same_run(runs[False], runs[True])


def test_runs_without_warm_run_on_a_shared_simulator_are_the_same(synthetic_run):
    # what Monte Carlo and the robustness table do: no untimed warm run/warm-up, and one
    # plant simulator per seed shared by the controllers and the ILC trials
    from catjump_opt.track.runner import make_simulator

    s = TrackSession.load(synthetic_run)
    assert s.settings.warm_run
    fast = s.without_warm_run()
    assert not fast.settings.warm_run
    sim = make_simulator(s.reference, PLANT, fast.settings)
    ref_open, ref_lqr = s.run("open-loop", PLANT), s.run("tvlqr", PLANT)
    assert_same_run(ref_open, fast.run("open-loop", PLANT, simulator=sim), tol=1e-12)
    assert_same_run(ref_lqr, fast.run("tvlqr", PLANT, simulator=sim), tol=1e-12)
    h_own, _ = s.ilc(PLANT, ILCOptions(trials=2))
    h_shared, last = fast.ilc(PLANT, ILCOptions(trials=2), simulator=sim)
    np.testing.assert_allclose(h_shared.criterion, h_own.criterion, rtol=1e-12)
    assert last.metrics.error is None
    rows, _ = s.monte_carlo("tvlqr", PLANT, [PLANT.seed])
    assert rows[0]["landed"] == ref_lqr.metrics.landed
    assert rows[0]["landing_error_m"] == pytest.approx(ref_lqr.metrics.landing_error_m,
                                                       abs=1e-12)
