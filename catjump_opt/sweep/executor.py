"""Executors: run one function over many items, results in completion order.

Two implementations share one interface (a context manager with :meth:`map_unordered`):

* :class:`SerialExecutor` - in this process, one item after the other (debugging, tests,
  machines without Dask);
* :class:`DaskExecutor` - on Dask distributed: a ``LocalCluster`` started for the duration of the
  ``with`` block (one single-threaded worker process per core by default), or an existing
  cluster given by its scheduler address.

``map_unordered(fn, items)`` pulls ``items`` *lazily*: at most :attr:`slots` items are in flight
and the next item is drawn only after the previous outcome was handed to the caller.  A
generator of items can therefore look at the results seen so far (the sweep's warm-start
scheduling does).  Failures never stop the iteration: each item gives one :class:`Outcome`
holding either the value or the exception (``fn``'s own, or Dask's ``KilledWorker`` when the
item kept killing workers).  ``fn`` and the items must be picklable for Dask (cloudpickle).

Example (Monte Carlo)::

    with make_executor(workers=2) as ex:
        for out in ex.map_unordered(simulate_one, seeds):
            if out.ok:
                collect(out.item, out.value)
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from catjump_opt.errors import CatjumpError


@dataclass(frozen=True)
class Outcome:
    """Result of one item.

    Attributes
    ----------
    item : any
        The item as given.
    value : any
        ``fn(item)`` (None on error).
    error : BaseException or None
    """

    item: Any
    value: Any = None
    error: BaseException | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


class SerialExecutor:
    """Run items one by one in this process."""

    slots = 1
    opened = True

    def __enter__(self) -> SerialExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def describe(self) -> str:
        return "serial (this process)"

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Outcome]:
        """Yield one :class:`Outcome` per item, in order."""
        for item in items:
            try:
                value = fn(item)
            except Exception as e:  # noqa: BLE001 - reported in the outcome
                yield Outcome(item, error=e)
            else:
                yield Outcome(item, value)


def _require_distributed():
    try:
        import distributed
    except ImportError:  # pragma: no cover - depends on the environment
        raise CatjumpError("Dask distributed is not installed: pip install 'dask[distributed]' "
                           "(or run serially)") from None
    return distributed


def _worker_environ() -> dict[str, Any]:
    """Environment of local worker processes: distributed's defaults without
    ``MALLOC_TRIM_THRESHOLD_``.

    distributed sets ``MALLOC_TRIM_THRESHOLD_=65536`` to hand memory back to the OS; that
    freezes glibc's adaptive trim threshold, and CasADi/Ipopt, which allocate a lot, then
    spend about 20 % more CPU per solve (measured: 5.5 s instead of 4.6 s per roof_direct
    solve with 3 intervals per phase).  ``OMP_NUM_THREADS=1`` and the like stay.
    """
    import dask

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    env["MALLOC_TRIM_THRESHOLD_"] = None  # None: not set (distributed skips None values)
    return env


class DaskExecutor:
    """Run items on Dask distributed.

    Parameters
    ----------
    address : str, optional
        Scheduler address of an existing cluster (``tcp://host:8786``).  Default: start a
        ``LocalCluster`` of ``workers`` single-threaded worker processes.
    workers : int, optional
        Local workers (default: one per core, ``os.cpu_count()``).  Ignored with ``address``.
    quiet : bool
        Silence the local cluster's logging below ERROR (worker restarts still show).
    """

    def __init__(self, address: str | None = None, workers: int | None = None,
                 quiet: bool = True):
        if workers is not None and (isinstance(workers, bool) or workers < 1):
            raise CatjumpError(f"workers must be >= 1, got {workers!r}")
        self.address = address
        self.workers = workers
        self.quiet = quiet
        self._client = None
        self._cluster = None

    def __enter__(self) -> DaskExecutor:
        distributed = _require_distributed()
        if self.address:
            try:
                self._client = distributed.Client(self.address, timeout="10s")
            except OSError as e:
                raise CatjumpError(f"cannot reach the Dask scheduler {self.address}: {e}") \
                    from None
        else:
            import dask

            n = self.workers or os.cpu_count() or 1
            with dask.config.set({"distributed.nanny.pre-spawn-environ": _worker_environ()}):
                self._cluster = distributed.LocalCluster(
                    n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                    silence_logs=logging.ERROR if self.quiet else logging.WARNING)
            self._client = distributed.Client(self._cluster)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._client = self._cluster = None

    @property
    def opened(self) -> bool:
        """True inside the ``with`` block."""
        return self._client is not None

    @property
    def client(self):
        if self._client is None:
            raise CatjumpError("DaskExecutor used outside its 'with' block")
        return self._client

    @property
    def slots(self) -> int:
        """Items in flight: the cluster's worker threads (at least 1)."""
        return max(1, sum(self.client.nthreads().values()))

    def describe(self) -> str:
        kind = f"scheduler {self.address}" if self.address else "LocalCluster"
        return f"Dask {kind}, {self.slots} worker thread(s)"

    def map_unordered(self, fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Outcome]:
        """Yield one :class:`Outcome` per item, as they complete."""
        distributed = _require_distributed()
        client = self.client
        source = iter(items)
        item_of: dict[Any, Any] = {}
        done = distributed.as_completed()

        def submit_next() -> bool:
            try:
                item = next(source)
            except StopIteration:
                return False
            fut = client.submit(fn, item, pure=False)
            item_of[fut.key] = item
            done.add(fut)
            return True

        for _ in range(self.slots):
            if not submit_next():
                break
        for fut in done:
            item = item_of.pop(fut.key)
            try:
                value = fut.result()
            except Exception as e:  # noqa: BLE001 - reported in the outcome
                outcome = Outcome(item, error=e)
            else:
                outcome = Outcome(item, value)
            fut.release()
            yield outcome
            submit_next()


def make_executor(scheduler: str | None = None, workers: int | None = None,
                  serial: bool = False) -> SerialExecutor | DaskExecutor:
    """The executor for the command-line options (serial, local cluster or remote)."""
    if serial:
        return SerialExecutor()
    return DaskExecutor(address=scheduler, workers=workers)
