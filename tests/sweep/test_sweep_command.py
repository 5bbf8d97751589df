"""``catjump sweep`` through the CLI (analytic solve injected where the command builds it)."""

import sweep_helpers as h

import catjump_opt.sweep.solver as solver_module
from catjump_opt.cli import main
from catjump_opt.sweep.table import read_results


def _write_sweep(folder, text):
    h.write_base(folder)
    path = folder / "s.toml"
    path.write_text(text)
    return path


SWEEP = """
[sweep]
base = "base.toml"
[[parameters]]
path = "environment.roof_y"
values = { start = 0.4, stop = 0.8, num = 5 }
[[variants]]
name = "floor"
[[variants]]
name = "roof"
phases_from = "roof.toml"
"""


def test_bad_sweep_config_exits_2_naming_the_key(tmp_path, capsys):
    path = _write_sweep(tmp_path, SWEEP.replace("num = 5", "num = 0"))
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--serial"]) == 2
    assert "parameters[0].values.num" in capsys.readouterr().err
    path = _write_sweep(tmp_path, SWEEP.replace('"environment.roof_y"', '"environment.rof"'))
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--serial"]) == 2
    assert "environment.rof" in capsys.readouterr().err


def test_serial_run_and_rerun(tmp_path, capsys, monkeypatch):
    fake_root = tmp_path / "fake"

    def fake_factory(runs_dir, plots=False):
        return h.FakeSolver(str(fake_root))

    monkeypatch.setattr(solver_module, "JumpPointSolver", fake_factory)
    path = _write_sweep(tmp_path, SWEEP)
    out = tmp_path / "o"
    assert main(["sweep", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "solved 10, skipped (already done) 0, failed 4" in text
    assert "warm-started points 8" in text and "cold-started points 2" in text
    rows = read_results(out / "results.csv")
    assert len(rows) == 10 and (out / "feasibility_map.png").exists()
    assert main(["sweep", str(path), "--out", str(out), "--serial", "--no-warm"]) == 0
    assert "solved 0, skipped (already done) 10" in capsys.readouterr().out
    assert sum(h.count_calls(fake_root, "start").values()) == 10
