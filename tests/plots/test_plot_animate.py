"""GIF animation and the ``catjump animate`` command."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image
from plot_fixtures import linear_q, make_jump_run, make_linear_csv

from catjump_opt.cli import main
from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.model.robot import build_robot_model
from catjump_opt.plots.animate import animate_run, build_animation, find_run_files
from catjump_opt.plots.trajectory import CHAIN_POINTS, load_run

JUMP_DURATION = 0.65  # s, the synthetic jump of plot_fixtures


@pytest.mark.parametrize("fps, speed", [(10.0, 1.0), (20.0, 0.5)])
def test_gif_frame_count_size_and_timing(jump_run, tmp_path, fps, speed):
    out = animate_run(jump_run, tmp_path / "m.gif", fps=fps, speed=speed, dpi=30)
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.size == (180, 150)  # 6 x 5 in at 30 dpi
        n = im.n_frames
        durations = []
        for k in range(n):
            im.seek(k)
            durations.append(im.info["duration"])
    assert abs(n - JUMP_DURATION * fps / speed) <= 1.0
    assert durations == [int(1000 / fps)] * n
    # the GIF plays the motion at `speed` x real time
    assert sum(durations) / 1000 == pytest.approx(JUMP_DURATION / speed, abs=1.5 / fps)


def test_animation_frames_draw_model_points_at_even_times(tmp_path):
    folder = tmp_path / "lin"
    folder.mkdir()
    make_linear_csv(folder / "trajectory.csv")  # no solution.json: default environment
    run = load_run(*find_run_files(folder))
    built = build_animation(run, fps=4.0, speed=1.0, dpi=30)
    np.testing.assert_allclose(built.times, np.linspace(0.0, 1.25, 6), atol=1e-14)
    model = build_robot_model()
    ax = built.figure.axes[0]
    lines = {ln.get_gid(): ln for ln in ax.get_lines()}
    for k, t in enumerate(built.times):
        built.draw(k)
        pts = np.array(model.points(linear_q(t)))  # t = 0.5: the post-switch row
        for c in ("F", "R"):
            ln = lines[f"robot-{c}"]
            np.testing.assert_allclose(np.vstack([ln.get_xdata(), ln.get_ydata()]),
                                       pts[:, list(CHAIN_POINTS[c])], atol=1e-12)
        label = [x for x in ax.texts if x.get_gid() == "label"][0].get_text()
        assert f"t = {t:.3f} s" in label and ("a" if t < 0.5 else "b") in label.split("\n")[1]
    assert built.phases == ("a", "a", "b", "b", "b", "b")
    # saving renders exactly one GIF frame per frame time
    from matplotlib.animation import PillowWriter

    built.animation.save(tmp_path / "lin.gif", writer=PillowWriter(fps=4), dpi=30)
    with Image.open(tmp_path / "lin.gif") as im:
        assert im.n_frames == built.times.size


def test_run_dir_lookup(tmp_path):
    sim = make_jump_run(tmp_path / "sim", csv_name="simulation.csv", with_json=False)
    assert find_run_files(sim) == (sim / "simulation.csv", None)
    both = make_jump_run(tmp_path / "both")
    make_jump_run(both, csv_name="simulation.csv", with_json=False)
    assert find_run_files(both) == (both / "trajectory.csv", both / "solution.json")
    assert find_run_files(both, "simulation")[0] == both / "simulation.csv"
    with pytest.raises(CatjumpError, match="trajectory.csv"):
        find_run_files(sim, "trajectory")
    with pytest.raises(CatjumpError, match="run folder not found"):
        find_run_files(tmp_path / "nope")
    with pytest.raises(ConfigError, match="source"):
        find_run_files(sim, "both")
    with pytest.raises(ConfigError, match="out"):
        animate_run(sim, tmp_path / "x.mp4")


def test_cli_writes_gif_for_a_simulation_folder(tmp_path, capsys):
    sim = make_jump_run(tmp_path / "sim", csv_name="simulation.csv", with_json=False)
    assert main(["animate", str(sim), "--fps", "10", "--dpi", "30"]) == 0
    gif = sim / "motion.gif"
    assert capsys.readouterr().out.strip() == str(gif)
    with Image.open(gif) as im:
        assert abs(im.n_frames - JUMP_DURATION * 10) <= 1


def test_cli_errors_exit_codes(tmp_path, capsys):
    missing = tmp_path / "no_such_run"
    assert main(["animate", str(missing)]) == 1
    assert str(missing) in capsys.readouterr().err
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "trajectory.csv").write_text("t,phase\n0,a\n")
    assert main(["animate", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "trajectory.csv" in err and "missing columns" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["animate", str(empty)]) == 1
    assert "no trajectory.csv or simulation.csv" in capsys.readouterr().err
    run = make_jump_run(tmp_path / "ok")
    assert main(["animate", str(run), "--fps", "0"]) == 2
    assert "fps" in capsys.readouterr().err
    assert not (run / "motion.gif").exists()
