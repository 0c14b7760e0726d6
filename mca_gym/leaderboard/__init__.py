"""The mca_gym leaderboard: score policies on fixed seeded suites next to the analytic reference.

Command line: ``mca-leaderboard`` or ``python -m mca_gym.leaderboard`` with the subcommands
``evaluate``, ``sweep``, ``render``, ``verify`` and ``aggregate`` (:mod:`mca_gym.leaderboard.cli`).

Modules, one job each:

* :mod:`~mca_gym.leaderboard.specs`: policy specs (``mca``, ``sb3:ALGO:PATH.zip``,
  ``module:factory``) and building policies from them.
* :mod:`~mca_gym.leaderboard.runners`: playing one seeded episode of an env family
  (MCAWaypoint ids; the PettingZoo formation env as ``formation_v0``).
* :mod:`~mca_gym.leaderboard.parallel`: many episodes in worker processes.
* :mod:`~mca_gym.leaderboard.evaluation`: :func:`evaluate` and :func:`combine_entries`.
* :mod:`~mca_gym.leaderboard.env_kwargs`: env constructor kwargs played on top of an env id
  (``--env-kwargs``), stored in the entry and in its default name.
* :mod:`~mca_gym.leaderboard.sweep`: one entry per level of a disturbance (``sweep``);
  :mod:`~mca_gym.leaderboard.sweep_report` draws and tabulates them.
* :mod:`~mca_gym.leaderboard.entry`: the JSON schema and atomic IO.
* :mod:`~mca_gym.leaderboard.tables`, :mod:`~mca_gym.leaderboard.plots`,
  :mod:`~mca_gym.leaderboard.render`: README tables, composite score and PNGs.
* :mod:`~mca_gym.leaderboard.verify`: re-running an entry and comparing every number.
* :mod:`~mca_gym.leaderboard.paths`, :mod:`~mca_gym.leaderboard.errors`: portable paths
  (relative to the repository root) and the user-error type (exit status 2).

``mca_gym`` never imports ``baselines`` at module level: the ``mca`` alias is an import path
resolved when a policy is built.
"""

from mca_gym.leaderboard.entry import SCHEMA_VERSION, read_entry
from mca_gym.leaderboard.errors import LeaderboardError, PolicyError
from mca_gym.leaderboard.evaluation import combine_entries, evaluate
from mca_gym.leaderboard.render import render
from mca_gym.leaderboard.verify import VerifyReport, verify_entry

__all__ = [
    "SCHEMA_VERSION",
    "LeaderboardError",
    "PolicyError",
    "VerifyReport",
    "combine_entries",
    "evaluate",
    "read_entry",
    "render",
    "verify_entry",
]
