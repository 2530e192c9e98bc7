"""Where a command's runs execute: the options ``--workers W`` and ``--dask [ADDRESS]``.

Shared by ``refrig tune``, ``tune-validate``, ``tune-front`` and ``refrig evaluate``: a local
process pool of W workers by default (:class:`refrig.benchmark.sweeps.LazyProcessPool`); with
``--dask ADDRESS`` the Dask scheduler at that address (``Client(ADDRESS).get_executor()``); with
``--dask`` alone a ``LocalCluster`` of W worker processes started for the command. The runs, and
so the results, are the same on every one of them.

The controllers registered at run time (a user's ``module:Class`` of ``refrig evaluate``) are
registered again in every Dask worker (:class:`RegisteringExecutor`), as the process pool does in
its workers (:func:`refrig.benchmark.sweeps.default_executor`); on a remote scheduler the user's
module must be importable by the workers.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
from concurrent.futures import Executor

__all__ = ["LOCAL_CLUSTER", "RegisteringExecutor", "add_executor_arguments", "executor_from_args",
           "local_pool"]

#: The value of ``--dask`` given without an address: a LocalCluster started here.
LOCAL_CLUSTER = "local"


def add_executor_arguments(parser: argparse.ArgumentParser,
                           default_workers: int | None = None) -> None:
    """Add ``--workers W`` (default ``default_workers``, or the number of cores if None) and
    ``--dask [ADDRESS]`` to ``parser``."""
    default = "the number of cores" if default_workers is None else str(default_workers)
    parser.add_argument("--workers", type=int, default=default_workers, metavar="W",
                        help=f"worker processes of the local pool or LocalCluster (default: "
                             f"{default})")
    parser.add_argument("--dask", nargs="?", const=LOCAL_CLUSTER, default=None,
                        metavar="ADDRESS",
                        help="run the runs on Dask: on the scheduler at ADDRESS "
                             "(e.g. tcp://host:8786), or on a LocalCluster of W processes "
                             "started here if no address is given")


class RegisteringExecutor(Executor):
    """An executor whose tasks first register, in the worker that runs them, the controllers
    registered at run time in the parent (:func:`refrig.benchmark.registry.added_entries`).

    A Dask worker, unlike the process pool's (whose initializer does it), starts without them;
    registering is idempotent and costs a dictionary update per task.

    Parameters
    ----------
    inner : concurrent.futures.Executor
        Where the tasks run (e.g. a Dask client's ``get_executor()``); not shut down here.
    entries : dict
        :func:`~refrig.benchmark.registry.added_entries` of the parent.
    path : list of str
        Folders put in front of the worker's ``sys.path`` if missing there (the parent's
        current folder, where a user's ``module:Class`` is found).
    """

    def __init__(self, inner: Executor, entries: dict, path: list[str]):
        self.inner = inner
        self.entries = dict(entries)
        self.path = list(path)

    def submit(self, fn, /, *args, **kwargs):
        """``fn(*args, **kwargs)`` on ``inner`` after the registration; returns its future."""
        return self.inner.submit(_registered_call, self.entries, self.path, fn, *args,
                                 **kwargs)


def _registered_call(entries: dict, path: list[str], fn, /, *args, **kwargs):
    from refrig.benchmark.registry import restore_entries

    for folder in reversed(path):
        if folder not in sys.path:
            sys.path.insert(0, folder)
    restore_entries(entries)
    return fn(*args, **kwargs)


def _quiet_distributed_logs() -> None:
    """In a Dask worker about to be closed: its ``distributed`` loggers report nothing below
    CRITICAL (the closing's comm errors are not the user's concern)."""
    # every one the worker has, not a list of today's names: Dask's configuration may give a
    # child its own level, which the parent's would not override
    for name in list(logging.root.manager.loggerDict):
        if name == "distributed" or name.startswith("distributed."):
            logging.getLogger(name).setLevel(logging.CRITICAL)


def local_pool(workers: int):
    """The local process pool of ``--workers`` (:class:`refrig.benchmark.sweeps.LazyProcessPool`),
    saying in one warning line when it runs fewer workers than asked (one per core at most)."""
    from refrig.benchmark.sweeps import LazyProcessPool

    cores = os.cpu_count() or 1
    if workers > cores:
        from refrig.errors import warn

        warn(f"--workers {workers}: this machine has {cores} core(s); the local pool runs "
             f"{cores} worker process(es) (more would only share the cores)")
    return LazyProcessPool(workers)


def executor_from_args(args: argparse.Namespace, command: str = "refrig"):
    """``(executor, close)`` for the options ``args.workers`` and ``args.dask``; ``command``
    (``"refrig tune"``) names who needs the ``tune`` extra when Dask is missing.

    Create it after the run-time controllers are registered: they are handed to the workers.

    Raises
    ------
    ValueError
        For ``--workers`` below 1, a missing ``distributed`` package, or a scheduler that
        cannot be reached.
    """
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if args.dask is None:
        pool = local_pool(workers)
        return pool, pool.shutdown
    from refrig.extras import require

    require("tune", "distributed", f"{command} --dask")
    from distributed import Client, LocalCluster

    from refrig.benchmark.registry import added_entries

    cluster = None
    if args.dask == LOCAL_CLUSTER:
        # its workers log errors only (the runs cancelled by Ctrl-C are no warning of theirs);
        # its scheduler's HTTP server takes a free port (the default 8787 may be another
        # cluster's, and taking another then warns)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
        client = Client(cluster)
    else:
        try:
            client = Client(args.dask, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ValueError(f"--dask {args.dask}: cannot reach the scheduler: {exc}") from None
    print(f"Dask: {client.scheduler_info().get('address', args.dask)}, "
          f"{len(client.scheduler_info().get('workers', {}))} workers", file=sys.stderr)
    executor = client.get_executor()

    def close():
        # cancel what is left (after Ctrl-C) before closing: closing the client under
        # waiting futures makes distributed log a traceback per future
        executor.shutdown(wait=False)
        if cluster is not None:
            # a worker of the cluster started here whose heartbeat meets the closing scheduler
            # logs that as an error with a traceback (a race of the closing, seen about once in
            # ten Ctrl-Cs): the closing is ours, so its workers stop reporting before it. A run's
            # own failure still reaches the command through its future.
            with contextlib.suppress(Exception):
                client.run(_quiet_distributed_logs, wait=True)
        client.close()
        if cluster is not None:
            cluster.close()

    added = added_entries()
    if added:
        executor = RegisteringExecutor(executor, added, [os.getcwd()])
    return executor, close
