"""Errors of the leaderboard tools.

:class:`LeaderboardError` is a user error (bad env id, suite, policy spec, checkpoint, entry
file, or a policy that misbehaves): the command line prints its message on one line and exits
with status 2, without a traceback. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class LeaderboardError(Exception):
    """A user error, reported as one line on stderr with exit status 2."""


class PolicyError(LeaderboardError):
    """The policy failed while playing: bad action, exception in ``predict`` or its factory."""


class Terminated(BaseException):
    """SIGTERM arrived: the command line stops its workers, writes nothing and exits with 143.

    A BaseException, like KeyboardInterrupt, so that no ``except Exception`` swallows it.
    """
