"""Where shards run: in-process, on local cores (multiprocessing), or on a Ray cluster.

Every backend calls the same pure :func:`~marsnav.verification.shard.run_shard` and hands the
arrays back to the driver, which writes them; so results do not depend on the backend, and a
Ray cluster needs no shared file system. Results are yielded as they finish (any order).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from marsnav.system.config import SystemConfig
from marsnav.verification.shard import run_shard
from marsnav.verification.spec import Arrays, Shard

Job = tuple[Shard, int, int, SystemConfig, float]
"""``(shard, seed, block_size, config, oracle_radius_m)``: the arguments of ``run_shard``."""

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _call(job: Job) -> tuple[Shard, Arrays]:
    return job[0], run_shard(*job)


def run_serial(jobs: Iterable[Job]) -> Iterator[tuple[Shard, Arrays]]:
    """In this process, in order (``--workers 1``; also what the tests compare against)."""
    for job in jobs:
        yield _call(job)


def run_local(jobs: list[Job], workers: int) -> Iterator[tuple[Shard, Arrays]]:
    """On ``workers`` local processes (spawned: no fork of a threaded parent).

    Each worker gets one BLAS thread: the shards are the parallelism, and oversubscribing two
    cores with 2 × n BLAS threads only slows everyone down.
    """
    if workers <= 1:
        yield from run_serial(jobs)
        return
    for name in _THREAD_VARS:  # inherited by the spawned children
        os.environ.setdefault(name, "1")
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        pending = {pool.submit(_call, job) for job in jobs}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield future.result()
        except BaseException:
            for future in pending:
                future.cancel()
            raise


def run_ray(jobs: list[Job], address: str | None, workers: int) -> Iterator[tuple[Shard, Arrays]]:
    """On Ray: ``address`` is a cluster (``ray://…``, ``host:port``), ``"auto"`` (the running
    cluster), or ``"local"`` / None (start a private local instance with ``workers`` CPUs).

    Ray is shut down afterwards only if this call started it. At most ``2 × CPUs`` tasks are in
    flight so that a million-episode campaign does not queue every result in the object store.
    """
    import ray

    started = False
    if not ray.is_initialized():
        if address in (None, "local"):
            ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False)
        else:
            try:
                ray.init(address=address, include_dashboard=False, log_to_driver=False)
            except ConnectionError as error:
                raise ValueError(f"cannot reach a Ray cluster at {address!r} ({error}); start one "
                                 "with `ray start --head`, or use --ray local") from error
        started = True
    try:
        remote = ray.remote(num_cpus=1)(_call)
        limit = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
        queue = list(jobs)
        in_flight = []
        while queue or in_flight:
            while queue and len(in_flight) < limit:
                in_flight.append(remote.remote(queue.pop(0)))
            done, in_flight = ray.wait(in_flight, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        if started:
            ray.shutdown()
