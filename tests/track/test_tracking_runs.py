"""Closed-loop runs on the synthetic landing (a simulation of the nominal plant)."""

import json

import numpy as np
import pytest

from catjump_opt.cli import main
from catjump_opt.control.trial_ilc import ILCOptions
from catjump_opt.errors import ConfigError
from catjump_opt.io import read_trajectory_csv
from catjump_opt.model.robot import Q_NAMES
from catjump_opt.sim.robot import build_robot_hybrid
from catjump_opt.track.controller import ContactForce
from catjump_opt.track.plant import PlantSpec
from catjump_opt.track.reference import load_reference
from catjump_opt.track.session import TrackSession


@pytest.fixture(scope="module")
def session(synthetic_run):
    return TrackSession.load(synthetic_run)


def test_reference_round_trips_the_csv_states(synthetic_run, session):
    """View states mapped back to redundant coordinates equal the CSV rows (knots)."""
    table = read_trajectory_csv(synthetic_run / "trajectory.csv")
    ref = session.reference
    land = ref.phases[1]
    q, _ = ref.maps["pinned_F"].to_redundant(land.x[-1], land.anchor)
    np.testing.assert_allclose(q, table.matrix(Q_NAMES)[-1], atol=1e-6)
    np.testing.assert_allclose(ref.x0[:12], table.matrix(Q_NAMES)[0], atol=1e-12)


def test_open_loop_on_the_nominal_plant_reproduces_the_reference(session):
    m = session.run("open-loop", PlantSpec()).metrics
    assert m.landed and m.final_mode == "F:roof"
    assert m.landing_error_m < 1e-6
    # what is left is the linear interpolation of the 1 ms reference grid (h² q''/8)
    assert max(m.max_tracking_error.values()) < 1e-3
    assert m.saturation_fraction == 0.0


def test_tvlqr_switches_phase_on_the_detected_event(session):
    run = session.run("tvlqr", PlantSpec(mass_error=0.1, seed=3))
    touch = [e.t for e in run.result.events if e.mode_after == "F:roof"]
    assert len(run.controller.switch_times) == 1
    name, t_sw = run.controller.switch_times[0]
    assert name == "land" and t_sw == pytest.approx(touch[0], abs=1e-12)
    assert t_sw != pytest.approx(session.reference.phases[1].t_start, abs=1e-6)


def test_tvlqr_beats_open_loop_under_mismatch_and_disturbance(session):
    """Same seeded plants: feedback roughly halves the tracking error in every phase."""
    for seed in (0, 1):
        plant = PlantSpec(mass_error=0.1, disturbance=0.3, seed=seed)
        ol = session.run("open-loop", plant).metrics
        tv = session.run("tvlqr", plant).metrics
        assert tv.landed
        for ph in ("flight", "land"):
            assert tv.rms_tracking_error[ph] < 0.7 * ol.rms_tracking_error[ph]


def test_ilc_halves_the_criterion_within_ten_trials(session):
    plant = PlantSpec(mass_error=0.1, disturbance=0.3, seed=1)
    hist, last = session.ilc(plant, ILCOptions(gain=0.5, trials=4))
    assert hist.criterion[-1] < 0.5 * hist.criterion[0]
    assert all(np.diff(hist.criterion) < 0)
    assert last.metrics.landed


def test_normal_force_prediction_equals_the_simulator_contact_force(session):
    """Stance force from Newton's law in the pinned view vs the redundant KKT multipliers."""
    ref = session.reference
    land = ref.phases[1]
    force = ContactForce(land)
    hy = build_robot_hybrid(ref.params, ref.env)
    rng = np.random.default_rng(0)
    for k in (0, land.n_grid // 2, land.n_grid - 1):
        u = land.u[k] + rng.uniform(-1, 1, 6)
        f0, Bf = force(land.x[k], land.anchor)
        f0, b = float(f0[0]), Bf[0]  # the normal row
        q, dq = ref.maps["pinned_F"].to_redundant(land.x[k], land.anchor)
        f_sim = hy.normal_forces(np.r_[q, dq], u, "F:roof")["F"]
        assert f0 + b @ u == pytest.approx(f_sim, rel=1e-8, abs=1e-8)


def test_plant_spec_is_seeded_bounded_and_validated():
    a, b = PlantSpec(mass_error=0.1, seed=5), PlantSpec(mass_error=0.1, seed=5)
    np.testing.assert_array_equal(a.mass_factors(), b.mass_factors())
    f = PlantSpec(mass_error=0.1, seed=6).mass_factors()
    assert np.all(np.abs(f - 1) <= 0.1) and not np.allclose(f, a.mass_factors())
    with pytest.raises(ConfigError, match="mass_error"):
        PlantSpec(mass_error=1.5)
    with pytest.raises(ConfigError, match="disturbance"):
        PlantSpec(disturbance=-1.0)


def test_bad_start_phase_names_the_key(synthetic_run):
    with pytest.raises(ConfigError, match="start_phase"):
        load_reference(synthetic_run, start_phase="nope")


def test_track_command_writes_csv_json_and_plot(synthetic_run, tmp_path):
    out = tmp_path / "o"
    assert main(["track", str(synthetic_run), "--controller", "tvlqr", "--out", str(out),
                 "--mass-error", "0.1", "--disturbance", "0.2", "--runs", "3"]) == 0
    rep = json.loads((out / "tracking.json").read_text())
    assert len(rep["runs"]) == 3 and [r["seed"] for r in rep["runs"]] == [0, 1, 2]
    assert 0.0 <= rep["success_rate"] <= 1.0
    r0 = rep["runs"][0]
    for key in ("landed", "landing_error_m", "max_tracking_error", "saturation_fraction"):
        assert key in r0
    assert set(r0["max_tracking_error"]) == {"flight", "land"}
    sim = read_trajectory_csv(out / "simulation.csv")
    assert np.all(sim["knot"] == 0) and sim.phases() == ["flight", "F:roof"]
    assert (out / "tracking.png").stat().st_size > 1000


def test_track_command_ilc_reports_the_criterion_per_trial(synthetic_run, tmp_path):
    out = tmp_path / "ilc"
    assert main(["track", str(synthetic_run), "--controller", "ilc", "--trials", "3",
                 "--mass-error", "0.1", "--out", str(out), "--no-plots"]) == 0
    rep = json.loads((out / "tracking.json").read_text())
    assert len(rep["criterion"]) == 3 and rep["criterion"][2] < rep["criterion"][0]


def test_track_command_refuses_bad_options(synthetic_run, tmp_path, capsys):
    assert main(["track", str(synthetic_run), "--out", str(tmp_path / "x"),
                 "--mass-error", "2"]) == 2
    assert "mass_error" in capsys.readouterr().err


def test_track_command_passes_tracker_options(synthetic_run, tmp_path):
    # ``--tracker feedback=false`` turns the TVLQR tracker into the event-indexed
    # feed-forward: the same run as ``--controller feedforward``, and unlike the default
    args = ["track", str(synthetic_run), "--mass-error", "0.1", "--seed", "2", "--no-plots",
            "--no-jit"]
    reps = {}
    for name, extra in (("ff", ["--controller", "feedforward"]),
                        ("off", ["--tracker", "feedback=false", "--tracker",
                                 "early_liftoff=none"]),
                        ("tv", [])):
        assert main(args + extra + ["--out", str(tmp_path / name)]) == 0
        reps[name] = json.loads((tmp_path / name / "tracking.json").read_text())
    assert reps["off"]["tracker"]["feedback"] is False
    assert reps["off"]["tracker"]["early_liftoff"] is None
    assert reps["tv"]["tracker"]["feedback"] is True
    err = {k: reps[k]["runs"][0]["max_tracking_error"] for k in reps}
    assert err["off"] == err["ff"]
    assert err["tv"] != err["ff"]


@pytest.mark.parametrize("item, named", [("bogus=1", "--tracker"),
                                         ("early_liftoff=soon", "--tracker early_liftoff"),
                                         ("feedback=1", "--tracker feedback"),
                                         ("release_time=none", "tracker.release_time"),
                                         ("cone_fraction", "--tracker")])
def test_track_command_names_bad_tracker_options(synthetic_run, tmp_path, capsys, item, named):
    assert main(["track", str(synthetic_run), "--out", str(tmp_path / "x"),
                 "--tracker", item]) == 2
    assert named in capsys.readouterr().err


def test_sensor_noise_is_seeded(session):
    a = session.run("tvlqr", PlantSpec(noise=1e-3, seed=4)).metrics
    b = session.run("tvlqr", PlantSpec(noise=1e-3, seed=4)).metrics
    c = session.run("tvlqr", PlantSpec(noise=1e-3, seed=5)).metrics
    clean = session.run("tvlqr", PlantSpec(seed=4)).metrics
    assert a.criterion == b.criterion and a.criterion != c.criterion
    assert a.criterion > 10 * clean.criterion
    assert a.landed


def test_robustness_command_writes_the_table(synthetic_run, tmp_path):
    out = tmp_path / "rob"
    assert main(["track", str(synthetic_run), "--robustness", "1", "--levels", "0.1:0.2",
                 "--trials", "2", "--out", str(out), "--no-plots"]) == 0
    rows = json.loads((out / "robustness.json").read_text())["rows"]
    assert [r["controller"] for r in rows] == ["open-loop", "tvlqr", "tvlqr+ilc"]
    assert all(r["runs"] == 1 and r["mass_error"] == 0.1 for r in rows)
    assert rows[2]["ilc_criterion_ratio_median"] < 1.0
    assert "| ±10 % | 0.2 | tvlqr |" in (out / "robustness.md").read_text()


def test_sliding_plant_slides_on_the_roof_without_moving_the_phases(synthetic_run):
    # the synthetic landing's no-slip impulse lies outside the friction cone (mu = 1): with
    # Coulomb contacts the fore toe lands sliding, then sticks.  The tracker switches to the
    # landing phase at the touchdown (into the sliding mode), not at the stick event; the
    # toe sliding on the roof counts as on the roof; compiled and Python trackers agree.
    from catjump_opt.track.runner import RunSettings

    runs = {}
    for compiled in (False, True):
        s = TrackSession.load(synthetic_run, settings=RunSettings(sliding=True,
                                                                  compiled=compiled))
        runs[compiled] = s.run("tvlqr", PlantSpec(mass_error=0.1, seed=3))
    run = runs[True]
    ev = run.result.events
    assert ev[0].name == "touchdown:F:block" and ev[0].mode_after.startswith("F:roof~")
    assert any(e.kind == "stick" and e.mode_after == "F:roof" for e in ev[1:])
    (name, t_sw), = run.controller.switch_times
    assert name == "land" and t_sw == pytest.approx(ev[0].t, abs=1e-12)
    m = run.metrics
    assert m.landed and m.error is None and m.landing_error_m is not None
    # the impulse at the touchdown is on the cone: |P_t| = mu P_n (roof: t = +x, n = +y)
    P = ev[0].impulse[:2]
    assert P[1] > 0 and abs(P[0]) == pytest.approx(1.0 * P[1], rel=1e-9)
    a, b = runs[False].result, runs[True].result
    assert [e.name for e in a.events] == [e.name for e in b.events] and a.mode == b.mode
    np.testing.assert_allclose([e.t for e in a.events], [e.t for e in b.events], atol=1e-9)
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    assert runs[False].controller.switch_times[0][0] == "land"


def test_simulation_csv_reports_the_sliding_plant_forces(synthetic_run, tmp_path):
    # the fore toe lands sliding on the roof (test above): in that segment the CSV's toe force
    # is the Coulomb plant's, on the friction cone |f_t| = mu f_n (mu = 1; roof: t = x, n = y),
    # and the accelerations are the sliding mode's (the no-slip ones would pin the toe)
    from catjump_opt.track.runner import RunSettings

    s = TrackSession.load(synthetic_run, settings=RunSettings(sliding=True))
    run = s.run("tvlqr", PlantSpec(mass_error=0.1, seed=3))
    table = read_trajectory_csv(s.write_simulation(tmp_path / "simulation.csv", run))
    sliding = [n for n in table.phases() if "~" in n]
    assert sliding
    phase = np.array(table.phase)
    for name in sliding:
        rows = phase == name
        f = table.matrix(["f_F_x", "f_F_y"])[rows]
        assert np.all(f[:, 1] > 0)
        np.testing.assert_allclose(np.abs(f[:, 0]), f[:, 1], rtol=1e-9)
        assert np.max(np.abs(table["dd_x_F"][rows])) > 1e-3  # the toe accelerates along x
