"""Play episodes as Ray tasks, on a local Ray instance or an existing cluster.

Each task is :func:`mca_gym.leaderboard.parallel.play_task`, the function the process pool runs:
it builds its own env and policy from the task (env id, policy spec, seed), plays one episode
with torch on one thread and returns its :class:`~mca_gym.leaderboard.runners.EpisodeResult`.
So the results are identical to the process backend's and do not depend on where or in which
order tasks run. On a cluster every node needs ``mca-gym`` installed and the policy's files
(checkpoints named by relative path) where the spec says, e.g. through a shared file system or
Ray's ``runtime_env={"working_dir": ...}`` (``RAY_RUNTIME_ENV``-style settings are Ray's own).
"""

from __future__ import annotations

from collections.abc import Sequence

from mca_gym.leaderboard.errors import LeaderboardError
from mca_gym.leaderboard.runners import EpisodeResult


def _ray():
    try:
        import ray
    except ImportError:
        raise LeaderboardError("--backend ray needs Ray: pip install 'mca-gym[ray]'") from None
    return ray


def run_tasks_ray(
    tasks: Sequence[object], *, address: str | None = None, progress: bool = True, desc: str = "evaluate"
) -> list[EpisodeResult]:
    """Results of the tasks (``parallel.Task``), in task order, computed by Ray tasks of one CPU each.

    Args:
        tasks: the episodes.
        address: Ray address (``auto``, ``ray://host:10001``); None joins the Ray instance this
            process already runs, or starts a local one (and stops it at the end).
        progress: show a tqdm bar on stderr (only when stderr is a terminal).
        desc: label of the bar.

    Raises:
        LeaderboardError: Ray is missing, or the first user error a task raised (the other
            tasks are cancelled).
    """
    from mca_gym.leaderboard.parallel import play_task, progress_bar

    ray = _ray()
    started = False
    if not ray.is_initialized():
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise LeaderboardError(f"cannot start or reach Ray (address {address!r}): {exc}") from None
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(play_task)
        refs = [remote.remote(task) for task in tasks]
        index = {ref: i for i, ref in enumerate(refs)}
        results: list[EpisodeResult | None] = [None] * len(tasks)
        pending = list(refs)
        with progress_bar(len(tasks), desc, progress) as bar:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    try:
                        results[index[ref]] = ray.get(ref)
                    except ray.exceptions.RayTaskError as exc:
                        for other in pending:
                            ray.cancel(other)
                        cause = exc.cause if isinstance(getattr(exc, "cause", None), BaseException) else None
                        if cause is not None:
                            raise cause from None
                        raise LeaderboardError(f"a Ray task failed: {exc}") from None
                    bar.update(1)
        return results  # type: ignore[return-value]
    finally:
        if started:
            ray.shutdown()

