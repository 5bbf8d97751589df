"""The sweep on a real Dask LocalCluster: worker crashes, exactly-once results, resume."""

import os

import pytest
import sweep_helpers as h

from catjump_opt.sweep.engine import run_sweep
from catjump_opt.sweep.executor import DaskExecutor, SerialExecutor
from catjump_opt.sweep.spec import parse_sweep
from catjump_opt.sweep.table import read_results

pytest.importorskip("distributed")
import cloudpickle  # noqa: E402  (a dependency of distributed)
import dask  # noqa: E402

cloudpickle.register_pickle_by_value(h)  # the workers cannot import the tests folder

YS = [0.3, 0.4, 0.5, 0.6, 0.65, 0.75]


def _spec(folder):
    h.write_base(folder)
    return parse_sweep({"sweep": {"base": "base.toml"},
                        "parameters": [{"path": "environment.roof_y", "values": YS}]},
                       folder=folder)


def _square(x):
    return x * x


def _environ(_):
    import os

    return os.environ.get("MALLOC_TRIM_THRESHOLD_"), os.environ.get("OMP_NUM_THREADS")


def test_executors_map_unordered_agree():
    items = list(range(7))
    with SerialExecutor() as ex:
        serial = {o.item: o.value for o in ex.map_unordered(_square, items)}
    with DaskExecutor(workers=2) as ex:
        assert ex.slots == 2
        outs = list(ex.map_unordered(_square, iter(items)))
        # local workers: one BLAS/OpenMP thread, glibc's adaptive malloc trimming kept
        (env,) = [o.value for o in ex.map_unordered(_environ, [0])]
    assert env == (os.environ.get("MALLOC_TRIM_THRESHOLD_"), "1")
    assert {o.item: o.value for o in outs} == serial == {i: i * i for i in items}
    assert all(o.ok for o in outs)


def test_a_killed_worker_loses_no_point_and_nothing_is_solved_twice(tmp_path):
    spec = _spec(tmp_path)
    victim = spec.points[2].key
    fake = h.FakeSolver(str(tmp_path / "fake"), crash_key=victim, delay_s=0.3)
    out = tmp_path / "out"
    with DaskExecutor(workers=2) as ex:
        rep = run_sweep(spec, out, solve_point=fake, executor=ex, progress=False, plot=False)
    assert (tmp_path / "fake" / f"crashed.{victim}").exists()  # the worker did die
    rows = read_results(out / "results.csv")
    assert sorted(r["key"] for r in rows) == sorted(p.key for p in spec.points)
    assert rep.errors == 0
    starts = h.count_calls(tmp_path / "fake", "start")
    dones = h.count_calls(tmp_path / "fake", "done")
    assert starts[victim] == 2  # killed once, then solved on a fresh worker
    assert dones == {p.key: 1 for p in spec.points}  # every point finished exactly once
    by_key = {r["key"]: r for r in rows}
    for p in spec.points:  # the results are those of the closed form
        ref = h.expected(p.config)
        assert by_key[p.key]["objective"] == pytest.approx(ref["objective"], rel=1e-14)
        assert by_key[p.key]["success"] is ref["success"]
    # a re-run computes nothing
    rep2 = run_sweep(spec, out, solve_point=fake, executor=SerialExecutor(), progress=False,
                     plot=False)
    assert rep2.solved == 0 and rep2.skipped == len(spec.points)
    assert h.count_calls(tmp_path / "fake", "start") == starts


def test_a_point_that_always_kills_its_worker_becomes_an_error_row(tmp_path):
    spec = _spec(tmp_path)
    victim = spec.points[1].key
    fake = h.FakeSolver(str(tmp_path / "fake"), crash_key=victim, crash_always=True)
    out = tmp_path / "out"
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        with DaskExecutor(workers=2) as ex:
            rep = run_sweep(spec, out, solve_point=fake, executor=ex, progress=False,
                            plot=False)
    assert rep.errors == 1 and rep.solved == len(spec.points)
    bad = [r for r in rep.rows if r["key"] == victim][0]
    assert bad["status"] == "error" and "KilledWorker" in bad["error"]
    assert h.count_calls(tmp_path / "fake", "start")[victim] == 2
    # the re-run (with a healthy solver) retries only that point
    healthy = h.FakeSolver(str(tmp_path / "fake"))
    before = h.count_calls(tmp_path / "fake", "done")
    rep2 = run_sweep(spec, out, solve_point=healthy, executor=SerialExecutor(),
                     progress=False, plot=False)
    assert rep2.solved == 1 and rep2.errors == 0
    after = h.count_calls(tmp_path / "fake", "done")
    assert after == dict(before, **{victim: 1})
