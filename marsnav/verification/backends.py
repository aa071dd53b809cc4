"""Where shards run: in-process, on local cores (multiprocessing), or on a Ray cluster.

Every backend calls the same pure :func:`~marsnav.verification.shard.run_shard` and hands the
arrays back to the driver, which writes them; so results do not depend on the backend, and a
Ray cluster needs no shared file system. Results are yielded as they finish (any order).
"""

from __future__ import annotations

import ctypes
import itertools
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from marsnav.env.config import quote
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


def _die_with(driver_pid: int) -> None:
    """Initialiser of every local worker: end with the driver, and leave Ctrl-C to it.

    A terminal's Ctrl-C reaches the whole process group; the driver alone decides what happens
    (it stops the workers and keeps the finished shards), so the workers ignore SIGINT. Linux's
    ``PR_SET_PDEATHSIG`` makes the kernel kill a worker when the driver dies, even by SIGKILL,
    which no clean-up code of the driver could handle; without it (another OS) a worker still
    exits once it finds its result pipe broken.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: rely on the broken pipe
            pass
    if os.getppid() != driver_pid:  # the driver died before prctl took effect
        os._exit(1)


_PR_SET_PDEATHSIG = 1
"""``<sys/prctl.h>``: deliver a signal to this process when its parent dies."""
_STOP_GRACE_S = 5.0
"""How long a worker may take to exit after SIGTERM before it is killed."""


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and end every worker now (a running shard is abandoned: it
    is redone on ``--resume``); waiting for it could take minutes at F2."""
    # The executor has no public handle on its processes; without one, shutdown still cancels.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + _STOP_GRACE_S
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join()


MAX_WORKERS = 256
"""The most local worker processes (or CPUs of a private Ray instance) a campaign starts: each is a
process with its own interpreter and package (about 200 MB), and the shards in flight grow with
them; beyond the machine's cores more only costs memory."""
IN_FLIGHT_PER_WORKER = 2
"""Jobs handed to the pool (or to Ray) per worker ahead of time: enough to keep every worker busy,
few enough that a campaign of any size holds only a handful of tasks and results at once."""


def run_local(jobs: Iterable[Job], workers: int) -> Iterator[tuple[Shard, Arrays]]:
    """On ``workers`` local processes (spawned: no fork of a threaded parent), taking the jobs
    lazily (at most :data:`IN_FLIGHT_PER_WORKER` per worker submitted at once).

    Each worker gets one BLAS thread: the shards are the parallelism, and oversubscribing two
    cores with 2 × n BLAS threads only slows everyone down. If the driver is interrupted (or
    the generator is closed early), every worker is ended before this returns; workers also die
    with the driver (:func:`_die_with`).
    """
    if workers <= 1:
        yield from run_serial(jobs)
        return
    for name in _THREAD_VARS:  # inherited by the spawned children
        os.environ.setdefault(name, "1")
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=_die_with,
                               initargs=(os.getpid(),))
    finished = False
    try:
        queue = iter(jobs)
        pending = {pool.submit(_call, job) for job in itertools.islice(queue, IN_FLIGHT_PER_WORKER * workers)}
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            pending |= {pool.submit(_call, job) for job in itertools.islice(queue, len(done))}
            for future in done:
                yield future.result()
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            _stop_workers(pool)


def run_ray(jobs: Iterable[Job], address: str | None, workers: int) -> Iterator[tuple[Shard, Arrays]]:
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
                raise ValueError(f"cannot reach a Ray cluster at {quote(address)} ({error}); start one "
                                 "with `ray start --head`, or use --ray local") from error
        started = True
    try:
        remote = ray.remote(num_cpus=1)(_call)
        limit = max(2, IN_FLIGHT_PER_WORKER * int(ray.cluster_resources().get("CPU", 1)))
        queue = iter(jobs)
        in_flight = [remote.remote(job) for job in itertools.islice(queue, limit)]
        while in_flight:
            in_flight += [remote.remote(job) for job in itertools.islice(queue, limit - len(in_flight))]
            done, in_flight = ray.wait(in_flight, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        if started:
            ray.shutdown()
