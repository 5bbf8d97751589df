"""``catjump check``'s ``resolution`` item: re-integration between knots.

Reference: the flight of :mod:`catjump_opt.track.synthetic` is a simulator output (the hybrid
simulator's Rosenbrock-W integration in the same redundant coordinates, its own steps), so it
obeys the dynamics between its rows.  Marking every 5th row as a knot, the check's own RK4 must find
only integration-level drift; a position error planted at one knot must show up there.
"""

from __future__ import annotations

import csv
import json

from catjump_opt.check import check_run
from catjump_opt.cli import main
from catjump_opt.track.synthetic import write_synthetic_run


def _flight_run(tmp_path, bump: float = 0.0):
    run = write_synthetic_run(tmp_path / "syn")
    path = run / "trajectory.csv"
    lines = path.read_text().splitlines(keepends=True)
    head = [ln for ln in lines if ln.startswith("#")]
    rows = list(csv.reader(ln for ln in lines if not ln.startswith("#")))
    h = rows[0]
    body = [r for r in rows[1:] if r[h.index("phase")] == "flight"]
    for i, r in enumerate(body):
        r[h.index("knot")] = "1" if i % 5 == 0 else "0"
    knots = [i for i, r in enumerate(body) if r[h.index("knot")] == "1"]
    k = knots[len(knots) // 2]
    body[k][h.index("th_F3")] = str(float(body[k][h.index("th_F3")]) + bump)
    with path.open("w", newline="") as fh:
        fh.writelines(head)
        csv.writer(fh).writerows([h] + body)
    sol = json.loads((run / "solution.json").read_text())
    sol.pop("impacts", None)
    (run / "solution.json").write_text(json.dumps(sol))
    return run, len(knots)


def test_simulated_motion_is_resolved(tmp_path):
    run, n = _flight_run(tmp_path)
    res = check_run(run).items["resolution"]
    assert res.rows == n - 1
    # the simulator's own integration error: Rosenbrock-W, 1 ms steps, adaptive sub-steps
    # (the tracking default; 2.5e-5 rad measured; two fixed 0.5 ms sub-steps gave 9e-5 in the
    # first 5 ms, the stiff friction start, one fixed sub-step 4e-4, the former RK4 2e-5)
    assert res.worst < 2e-4, res.where
    assert check_run(run, tolerances={"resolution": 2e-4}).items["resolution"].passed


def test_planted_drift_fails_the_criterion(tmp_path, capsys):
    run, _ = _flight_run(tmp_path, bump=0.003)
    res = check_run(run).items["resolution"]
    assert 2.5e-3 < res.worst < 3.5e-3, res.worst
    assert res.passed  # report-only by default
    assert not check_run(run, tolerances={"resolution": 1e-3}).items["resolution"].passed
    main(["check", str(run), "--max-defect", "1e-3"])
    line = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("resolution")]
    assert line and "FAIL" in line[0]
