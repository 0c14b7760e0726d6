"""Play many episodes, in this process, in a pool of worker processes or as Ray tasks, with a progress bar.

Workers are started with the ``forkserver`` method where the platform has it, else ``spawn``
(never plain ``fork``, which is unsafe with threads from torch or BLAS). Each task builds its
own env and policy, so results do not depend on the number of workers or on the order in
which the tasks run. Torch, if a policy uses it, runs single-threaded in every case, so that
its floating point reductions are the same in the pool and in this process.

The pool never outlives its parent: on any exception in this process (a user error, Ctrl-C,
the command line's SIGTERM handler) the workers are terminated at once, and each worker
watches a pipe whose only write end this process holds, so that it exits by itself when this
process dies, even by SIGKILL. The forkserver and the resource tracker then exit too (they
live only as long as some process holds their pipes).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
import threading
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

from mca_gym.leaderboard.errors import LeaderboardError
from mca_gym.leaderboard.runners import EpisodeResult, runner_for
from mca_gym.leaderboard.specs import PolicySpec, policy_source


@dataclass(frozen=True)
class Task:
    """One episode to play."""

    env_id: str
    spec: PolicySpec
    seed: int
    keep_trajectory: bool = False
    env_kwargs: Mapping[str, Any] | None = None
    """Env constructor kwargs on top of the id (:mod:`mca_gym.leaderboard.env_kwargs`)."""


def cpu_count() -> int:
    """CPUs this process may run on (its affinity mask where the platform has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def default_workers() -> int:
    """min(cpu count, 2)."""
    return max(1, min(cpu_count(), 2))


def _torch_single_thread() -> None:
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)


@contextlib.contextmanager
def _single_thread_here() -> Iterator[None]:
    torch = sys.modules.get("torch")
    before = torch.get_num_threads() if torch is not None else None
    try:
        yield
    finally:
        torch = sys.modules.get("torch")
        if torch is not None and before is not None and torch.get_num_threads() != before:
            torch.set_num_threads(before)


def play_task(task: Task) -> EpisodeResult:
    """Play one task's episode (in a worker or in this process)."""
    source = policy_source(task.spec)
    _torch_single_thread()
    return runner_for(task.env_id).play(task.env_id, source, task.seed, task.keep_trajectory, task.env_kwargs)


def _watch_parent(conn: Connection) -> None:
    """Worker initializer: exit as soon as the parent's end of ``conn`` closes (the parent died).

    The parent never sends anything, so ``recv_bytes`` returns only by EOFError (or OSError)
    when the last write end closes, which the kernel does when the parent process ends.
    """

    def watch() -> None:
        with contextlib.suppress(EOFError, OSError):
            conn.recv_bytes()
        os._exit(1)

    threading.Thread(target=watch, name="mca-gym-parent-watch", daemon=True).start()


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel what is pending and terminate the workers now (running episodes are abandoned)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.terminate()
    for proc in processes:
        with contextlib.suppress(Exception):
            proc.join(timeout=10)
    pool.shutdown(wait=True)


def _context() -> multiprocessing.context.BaseContext:
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" in methods:
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["mca_gym.leaderboard.parallel"])
        return ctx
    return multiprocessing.get_context("spawn")


def progress_bar(total: int, desc: str, enabled: bool):
    """A tqdm bar over episodes on stderr (shown only when stderr is a terminal and ``enabled``)."""
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="episode", disable=None if enabled else True, file=sys.stderr, leave=False)


BACKENDS = ("process", "ray")
"""Where episodes run: ``process`` (this process or a local pool) or ``ray`` (Ray tasks)."""


def check_backend(backend: str) -> str:
    """The backend name, LeaderboardError for an unknown one."""
    if backend not in BACKENDS:
        raise LeaderboardError(f"--backend must be one of {list(BACKENDS)}, got {backend!r}")
    return backend


def run_tasks(
    tasks: Sequence[Task],
    workers: int,
    *,
    progress: bool = True,
    desc: str = "evaluate",
    backend: str = "process",
    ray_address: str | None = None,
) -> list[EpisodeResult]:
    """Results of the tasks, in task order; the same whatever the backend and worker count.

    Args:
        tasks: the episodes.
        workers: processes of the ``process`` backend; 1 plays everything in this process.
            Ray schedules its tasks on the cluster's CPUs instead.
        progress: show a tqdm bar on stderr (only when stderr is a terminal).
        desc: label of the bar.
        backend: ``"process"`` or ``"ray"`` (:mod:`mca_gym.leaderboard.ray_backend`).
        ray_address: the Ray cluster for ``backend="ray"``; None: the running or a new local Ray.

    Raises:
        LeaderboardError: the first user error a task raised (pending tasks are cancelled).
    """
    if check_backend(backend) == "ray":
        from mca_gym.leaderboard.ray_backend import run_tasks_ray

        return run_tasks_ray(tasks, address=ray_address, progress=progress, desc=desc)
    results: list[EpisodeResult | None] = [None] * len(tasks)
    with progress_bar(len(tasks), desc, progress) as bar:
        if workers <= 1 or len(tasks) <= 1:
            with _single_thread_here():
                for i, task in enumerate(tasks):
                    results[i] = play_task(task)
                    bar.update(1)
            return results  # type: ignore[return-value]
        ctx = _context()
        read_end, write_end = ctx.Pipe(duplex=False)  # workers read; only this process holds write_end
        pool = ProcessPoolExecutor(
            max_workers=min(workers, len(tasks)), mp_context=ctx, initializer=_watch_parent, initargs=(read_end,)
        )
        try:
            futures = {pool.submit(play_task, task): i for i, task in enumerate(tasks)}
            pending = set(futures)
            while pending:
                done, pending = wait(pending, return_when=FIRST_EXCEPTION)
                for fut in done:
                    results[futures[fut]] = fut.result()  # re-raises a worker's exception
                    bar.update(1)
        except BaseException:
            _stop_pool(pool)
            raise
        else:
            pool.shutdown(wait=True)
        finally:
            write_end.close()
            read_end.close()
    return results  # type: ignore[return-value]
