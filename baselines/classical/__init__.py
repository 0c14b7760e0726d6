"""Classical controllers for MCAWaypoint beside the MCA: the dynamic window (Fox et al. 1997),
artificial potential fields (Khatib 1986), pure pursuit (Coulter 1992, no obstacle avoidance)
and nonlinear model predictive control (CasADi and IPOPT, the optional extra ``mca-gym[mpc]``).

``dwa``, ``apf``, ``pure_pursuit`` and ``mpc`` are the factories the leaderboard specs
``classical:dwa``, ``classical:apf``, ``classical:pure_pursuit`` and ``classical:mpc`` name.
The MPC's module is :mod:`baselines.classical.nmpc` (a submodule called ``mpc`` would replace
the factory ``mpc`` as the package's attribute once imported).
"""

from typing import Any

from baselines.classical.policy import APFPolicy, ClassicalPolicy, DWAPolicy, PurePursuitPolicy

dwa = DWAPolicy.from_env
apf = APFPolicy.from_env
pure_pursuit = PurePursuitPolicy.from_env


def mpc(env: Any, config: Any = None) -> ClassicalPolicy:
    """:class:`baselines.classical.nmpc.MPCPolicy` for ``env``; CasADi is imported only here.

    Raises:
        ImportError: without CasADi, naming the extra that installs it.
    """
    try:
        from baselines.classical.nmpc import MPCPolicy
    except ImportError as exc:
        raise ImportError(f"classical:mpc needs CasADi: pip install 'mca-gym[mpc]' ({exc})") from None
    return MPCPolicy.from_env(env, config)


__all__ = ["APFPolicy", "ClassicalPolicy", "DWAPolicy", "PurePursuitPolicy", "apf", "dwa", "mpc", "pure_pursuit"]
