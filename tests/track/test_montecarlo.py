"""Monte Carlo through pluggable executors (plain loop, outcome-yielding executors)."""

import pickle
from dataclasses import dataclass

from catjump_opt.track.montecarlo import MonteCarloTask, SerialLoop, monte_carlo
from catjump_opt.track.plant import PlantSpec


@dataclass(frozen=True)
class _Outcome:
    item: object
    value: object = None
    error: BaseException | None = None


class _OutcomeExecutor:
    """Yields outcome objects in reverse order, like an unordered distributed executor."""

    def map_unordered(self, fn, items):
        for item in reversed(list(items)):
            try:
                yield _Outcome(item, fn(item))
            except Exception as e:  # noqa: BLE001
                yield _Outcome(item, error=e)


def _fake_run(task):
    if task.plant.seed == 2:
        raise RuntimeError("boom")
    return {"seed": task.plant.seed, "landed": task.plant.seed % 2 == 0}


def _tasks(n):
    return [MonteCarloTask("run", "tvlqr", PlantSpec(mass_error=0.1, seed=s)) for s in range(n)]


def test_serial_loop_and_outcome_executor_give_the_same_sorted_results():
    ok = [t for t in _tasks(5) if t.plant.seed != 2]
    a, ra = monte_carlo(ok, _fake_run, SerialLoop())
    b, rb = monte_carlo(ok, _fake_run, _OutcomeExecutor())
    assert a == b and [r["seed"] for r in a] == [0, 1, 3, 4]
    assert ra == rb == 0.5


def test_a_failed_item_counts_as_not_landed_and_keeps_its_seed():
    out, rate = monte_carlo(_tasks(4), _fake_run, _OutcomeExecutor())
    failed = [r for r in out if r["seed"] == 2][0]
    assert failed["landed"] is False and "boom" in failed["error"]
    assert rate == 1 / 4  # seed 0 only (seed 2 failed, 1 and 3 odd)


def test_tasks_are_picklable_for_process_executors():
    t = _tasks(1)[0]
    assert pickle.loads(pickle.dumps(t)) == t
