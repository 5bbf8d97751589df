"""Time-series and stick-figure plots: what is drawn equals independently computed values."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import matplotlib.pyplot as plt
import numpy as np
import pytest
from plot_fixtures import JUMP_PHASES, JUMP_TAU_MAX, jump_q, linear_q, make_jump_run

from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.io import read_trajectory_csv
from catjump_opt.model.robot import build_robot_model
from catjump_opt.params import ChainParams, Environment, RobotParams
from catjump_opt.plots import trajectory as tr


def _fk(q_chain: np.ndarray, l) -> np.ndarray:
    """Joints (2, 5) of one chain, written independently of the model: toe + cumulative links."""
    phi = np.cumsum(q_chain[2:6])
    steps = np.vstack([np.array(l) * np.cos(phi), np.array(l) * np.sin(phi)])
    return np.hstack([q_chain[:2, None], q_chain[:2, None] + np.cumsum(steps, axis=1)])


def _line(ax, gid):
    found = [ln for ln in ax.get_lines() if ln.get_gid() == gid]
    assert len(found) == 1, gid
    return found[0]


def test_stick_figure_points_equal_model_points(linear_csv):
    table = read_trajectory_csv(linear_csv)
    p = RobotParams()
    model = build_robot_model(p)
    fig = tr.plot_snapshots(table, Environment(), p, n_frames=6)
    ax = fig.axes[0]
    for k, t in enumerate(np.linspace(0.0, 1.25, 6)):  # frame k's time, includes t = 0.5
        q = linear_q(t)
        pts = np.array(model.points(q))
        jR = _fk(q[6:], p.rear.l)
        jF = _fk(q[:6], p.fore.l)
        ref = {"F": np.hstack([jF[:, :4], jR[:, 4:5]]), "R": jR}  # polylines end at the junction
        for c in ("F", "R"):
            ln = _line(ax, f"robot{k}-{c}")
            drawn = np.vstack([ln.get_xdata(), ln.get_ydata()])
            np.testing.assert_allclose(drawn, ref[c], atol=1e-12)
            np.testing.assert_allclose(drawn, pts[:, list(tr.CHAIN_POINTS[c])], atol=1e-12)
    # fading: later frames are more opaque
    alphas = [_line(ax, f"robot{k}-F").get_alpha() for k in range(6)]
    assert alphas == sorted(alphas) and alphas[0] < alphas[-1] == pytest.approx(1.0)


def test_snapshots_environment_com_and_contacts(jump_run):
    run = tr.load_run(jump_run / "trajectory.csv", jump_run / "solution.json")
    model = build_robot_model(run.params, run.env)
    fig = tr.plot_snapshots(run.table, run.env, run.params, n_frames=5, model=model)
    ax = fig.axes[0]
    # block x <= wall_x, y <= roof_y: the patch's right edge is the wall, its top the roof
    block = [pa for pa in ax.patches if pa.get_gid() == "block"][0]
    assert block.get_x() + block.get_width() == pytest.approx(run.env.wall_x)
    assert block.get_y() + block.get_height() == pytest.approx(run.env.roof_y)
    floor = [pa for pa in ax.patches if pa.get_gid() == "floor"][0]
    assert floor.get_y() + floor.get_height() == pytest.approx(run.env.floor_y)
    # the centre-of-mass path is the mass-weighted mean of the link centres (own derivation)
    com = _line(ax, "com")
    q = run.table.matrix(tr.Q_NAMES)
    i = 7
    mass = 0.0
    acc = np.zeros(2)
    for o, c in ((0, run.params.fore), (6, run.params.rear)):
        phi = np.cumsum(q[i, o + 2 : o + 6])
        base = q[i, o : o + 2].copy()
        for k in range(4):
            e = np.array([math.cos(phi[k]), math.sin(phi[k])])
            acc += c.m[k] * (base + c.a[k] * e)
            mass += c.m[k]
            base = base + c.l[k] * e
    np.testing.assert_allclose([com.get_xdata()[i], com.get_ydata()[i]], acc / mass, atol=1e-12)
    # one marker per touchdown at the toe's position on the phase's first row
    marks = [ln for ln in ax.get_lines() if ln.get_gid() == "contact"]
    expected = []
    for _name, t0, _, cF, cR, _ in JUMP_PHASES:
        qq = jump_q(t0)
        if cF:
            expected.append(qq[0:2])
        if cR:
            expected.append(qq[6:8])
    got = [np.array([m.get_xdata()[0], m.get_ydata()[0]]) for m in marks]
    assert len(got) == 3
    np.testing.assert_allclose(got, expected, atol=1e-12)
    # the wall touchdown lies on the wall, the roof touchdown on the roof
    assert got[1][0] == pytest.approx(run.env.wall_x)


def test_time_series_lines_bands_impacts_and_limits(jump_run):
    run = tr.load_run(jump_run / "trajectory.csv", jump_run / "solution.json")
    t = run.table["t"]
    fig = tr.plot_torques(run.table, run.tau_max, run.phases, run.impacts)
    ax = fig.axes[0]
    for n in tr.TAU_NAMES:
        ln = [x for x in ax.get_lines() if x.get_label() == n][0]
        np.testing.assert_array_equal(ln.get_xdata(), t)
        np.testing.assert_array_equal(ln.get_ydata(), run.table[n])
    lim = sorted(float(x.get_ydata()[0]) for x in ax.get_lines() if x.get_gid() == "tau_max")
    assert lim == [-JUMP_TAU_MAX, JUMP_TAU_MAX]
    bands = [pa for pa in ax.patches if (pa.get_gid() or "").startswith("phase-")]
    assert [b.get_gid() for b in bands] == [f"phase-{p[0]}" for p in JUMP_PHASES]
    for b, p in zip(bands, JUMP_PHASES, strict=True):
        x0, x1 = b.get_x(), b.get_x() + b.get_width()  # axvspan: a Rectangle in data x
        assert (x0, x1) == pytest.approx((p[1], p[2]))
    imp = sorted(float(x.get_xdata()[0]) for x in ax.get_lines() if x.get_gid() == "impact")
    assert imp == pytest.approx([p[1] for p in JUMP_PHASES if p[5]])
    labels = {x.get_text() for x in ax.texts}
    assert {p[0] for p in JUMP_PHASES} <= labels
    fig = tr.plot_joint_angles(run.table)
    names = {x.get_label() for x in fig.axes[0].get_lines()}
    assert {f"th_{c}{j}" for c in "FR" for j in range(1, 5)} <= names
    assert plt.get_fignums() == []  # nothing registered with pyplot


def test_contact_forces_in_surface_axes(jump_run):
    table = read_trajectory_csv(jump_run / "trajectory.csv")
    comp = tr.contact_force_components(table, "surface")
    cR = np.array(table.contact_R)
    fx, fy = table["f_R_x"], table["f_R_y"]
    wall, floor = cR == "wall", cR == "floor"
    # wall: normal along +x (free side x > wall_x), tangential along +y; floor: the reverse
    np.testing.assert_array_equal(comp["f_R_n"][wall], fx[wall])
    np.testing.assert_array_equal(comp["f_R_t"][wall], fy[wall])
    np.testing.assert_array_equal(comp["f_R_n"][floor], fy[floor])
    np.testing.assert_array_equal(comp["f_R_t"][floor], fx[floor])
    assert np.all(np.isnan(comp["f_R_n"][cR == ""]))
    roof = np.array(table.contact_F) == "roof"
    np.testing.assert_array_equal(comp["f_F_n"][roof], table["f_F_y"][roof])
    assert roof.any() and wall.any() and floor.any()
    knot = table["knot"] > 0.5
    assert 0 < knot.sum() < table.n_rows
    fig = tr.plot_contact_forces(table)  # default: knot rows only
    ln = _line(fig.axes[0], "f_R_n")
    np.testing.assert_array_equal(ln.get_xdata(), table["t"][knot])
    np.testing.assert_array_equal(ln.get_ydata(), comp["f_R_n"][knot])
    fig = tr.plot_contact_forces(table, rows="all")
    np.testing.assert_array_equal(_line(fig.axes[0], "f_R_n").get_ydata(), comp["f_R_n"])
    with pytest.raises(ConfigError, match="rows"):
        tr.plot_contact_forces(table, rows="some")
    world = tr.contact_force_components(table, "world")
    np.testing.assert_array_equal(world["f_R_x"], fx)
    with pytest.raises(ConfigError, match="frame"):
        tr.contact_force_components(table, "polar")


def test_load_run_reads_json_and_detects_impacts(tmp_path):
    env = Environment(wall_x=-0.35, roof_y=0.45)
    rear = ChainParams(l=(0.1, 0.12, 0.09, 0.15))
    params = RobotParams(rear=rear)
    folder = make_jump_run(tmp_path / "r", env=env, params=params)
    run = tr.load_run(folder / "trajectory.csv", folder / "solution.json")
    assert run.env == env
    assert run.params == params  # per-chain {"fore", "rear"} layout of solution.json
    assert run.tau_max == JUMP_TAU_MAX and run.name == "synthetic_jump"
    assert run.solver["iterations"] == 42
    assert [p.name for p in run.phases] == [p[0] for p in JUMP_PHASES]
    assert [p.contact for p in run.phases] == ["R:floor", "flight", "R:wall", "flight", "F:roof"]
    # velocity jumps are found in the CSV alone, lift-offs (continuous velocity) are not
    assert tr.impact_times(run.table) == pytest.approx((0.35, 0.6))
    assert run.impacts == pytest.approx((0.35, 0.6))
    bare = tr.load_run(folder / "trajectory.csv", None)
    assert bare.env == Environment() and bare.params == RobotParams() and bare.tau_max is None
    assert bare.impacts == pytest.approx((0.35, 0.6)) and bare.solver == {}


def test_bad_inputs_name_the_file_and_key(tmp_path, jump_run):
    with pytest.raises(CatjumpError, match="nope.csv"):
        tr.load_run(tmp_path / "nope.csv")
    lines = (jump_run / "trajectory.csv").read_text().splitlines()
    header = lines[0].split(",")
    j = header.index("th_F2")
    row = lines[3].split(",")
    row[j] = "nan"
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([lines[0], lines[1], lines[2], ",".join(row)]) + "\n")
    with pytest.raises(CatjumpError, match="th_F2"):
        tr.load_run(bad)
    swapped = tmp_path / "swapped.csv"
    swapped.write_text("\n".join([lines[0], lines[3], lines[1]]) + "\n")
    with pytest.raises(CatjumpError, match="'t' decreases"):
        tr.load_run(swapped)
    empty = tmp_path / "empty.csv"
    empty.write_text(lines[0] + "\n")
    with pytest.raises(CatjumpError, match="no data rows"):
        tr.load_run(empty)
    data = json.loads((jump_run / "solution.json").read_text())
    data["parameters"]["m"] = [0.1, -1.0, 0.2, 0.3]
    js = tmp_path / "solution.json"
    js.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=r"parameters\.m\[1\]"):
        tr.load_run(jump_run / "trajectory.csv", js)
    data["parameters"]["m"] = 0.2
    data["environment"]["roof_y"] = "high"
    js.write_text(json.dumps(data))
    with pytest.raises(ConfigError, match=r"environment\.roof_y"):
        tr.load_run(jump_run / "trajectory.csv", js)


def test_plot_modules_do_not_import_matplotlib_at_import():
    code = ("import sys; import catjump_opt.plots.trajectory, catjump_opt.plots.summary, "
            "catjump_opt.plots.animate, catjump_opt.commands.animate; "
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
