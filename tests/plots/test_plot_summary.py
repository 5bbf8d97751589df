"""``summary.png``: written, of the documented pixel size, fast, titled from solution.json."""

from __future__ import annotations

import time

import pytest
from PIL import Image

from catjump_opt.errors import CatjumpError, ConfigError
from catjump_opt.plots.summary import SUMMARY_DPI, SUMMARY_FIGSIZE, summary_figure, summary_title
from catjump_opt.plots.trajectory import load_run


def test_summary_png_size_and_speed(jump_run, tmp_path):
    out = tmp_path / "sub" / "summary.png"
    summary_figure(jump_run / "trajectory.csv", jump_run / "solution.json", out)  # warm imports
    # CPU time of this process: the wall clock of a shared CI machine measures the neighbours
    t0 = time.process_time()
    got = summary_figure(jump_run / "trajectory.csv", jump_run / "solution.json", out)
    elapsed = time.process_time() - t0
    assert got == out and out.is_file()
    with Image.open(out) as im:
        assert im.format == "PNG"
        assert im.size == (round(SUMMARY_FIGSIZE[0] * SUMMARY_DPI),
                           round(SUMMARY_FIGSIZE[1] * SUMMARY_DPI))
        # not blank: the figure has many distinct colours (bands, lines, block)
        assert len(im.convert("RGB").getcolors(maxcolors=1 << 20)) > 50
    assert elapsed < 2.0, f"summary took {elapsed:.2f} s of CPU"
    assert [p.name for p in tmp_path.joinpath("sub").iterdir()] == ["summary.png"]  # no temp


def test_summary_small_dpi_and_without_json(jump_run, tmp_path):
    out = summary_figure(jump_run / "trajectory.csv", None, tmp_path / "s.png", dpi=30,
                         figsize=(8.0, 9.0))
    with Image.open(out) as im:
        assert im.size == (240, 270)
    with pytest.raises(ConfigError, match="dpi"):
        summary_figure(jump_run / "trajectory.csv", None, tmp_path / "s.png", dpi=0)
    with pytest.raises(CatjumpError, match="missing.csv"):
        summary_figure(tmp_path / "missing.csv", None, tmp_path / "s.png")


def test_summary_title_reports_solver(jump_run):
    run = load_run(jump_run / "trajectory.csv", jump_run / "solution.json")
    title = summary_title(run)
    assert "Solve_Succeeded" in title and "1.2345" in title and "42 iterations" in title
    assert title.startswith("synthetic_jump")
    bare = load_run(jump_run / "trajectory.csv")
    assert "no solver information" in summary_title(bare)


def test_summary_of_a_diverged_solve_still_written(jump_run, tmp_path):
    """Non-finite coordinates skip the stick figures instead of failing ``catjump solve``."""
    lines = (jump_run / "trajectory.csv").read_text().splitlines()
    header = lines[0].split(",")
    j = header.index("th_R3")
    rows = []
    for line in lines[1:]:
        r = line.split(",")
        r[j] = "nan"
        rows.append(",".join(r))
    csv = tmp_path / "trajectory.csv"
    csv.write_text("\n".join([lines[0], *rows]) + "\n")
    with pytest.raises(CatjumpError, match="th_R3"):
        load_run(csv)  # the strict check still refuses it (e.g. for the animation)
    out = summary_figure(csv, jump_run / "solution.json", tmp_path / "summary.png", dpi=30)
    with Image.open(out) as im:
        assert im.size == (330, 390)
