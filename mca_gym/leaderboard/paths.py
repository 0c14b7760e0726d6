"""Portable paths: what the entries store instead of absolute machine paths.

Paths in entries (checkpoints, VecNormalize files) are relative to the entry's **root**:

* the repository that holds the entry file: the nearest folder above it that is a checkout
  of this project (a ``pyproject.toml`` and a ``mca_gym/`` package) or a git work tree (a
  ``.git``). So ``leaderboards/<env>/<name>.json`` and ``runs/leaderboard/<env>/<name>.json``
  of a checkout resolve against the checkout;
* outside any repository, the folder that holds the leaderboard folder: ``<out>/..`` for the
  entry ``<out>/<env>/<name>.json``.

A checkpoint must lie under the root of the entry that names it, so an entry means the same
wherever its checkout (or folder) is copied, whether mca_gym is installed editable or not.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import mca_gym
from mca_gym.leaderboard.errors import LeaderboardError

_SPEC_WITH_PATH = re.compile(r"^(sb3:[A-Za-z0-9_]+:)(.+)$", re.IGNORECASE)


def repo_root() -> Path:
    """The folder that holds the installed ``mca_gym`` package (site-packages for a wheel)."""
    return Path(mca_gym.__file__).resolve().parent.parent


def is_checkout(folder: Path) -> bool:
    """Whether ``folder`` is a checkout of this project (``pyproject.toml`` and ``mca_gym/``)."""
    return (folder / "pyproject.toml").is_file() and (folder / "mca_gym" / "__init__.py").is_file()


def checkout_root(start: str | os.PathLike[str]) -> Path | None:
    """The nearest checkout at or above ``start`` (which need not exist), or None."""
    here = Path(start).expanduser().resolve()
    for folder in (here, *here.parents):
        if is_checkout(folder):
            return folder
    return None


def repository_root(start: str | os.PathLike[str]) -> Path | None:
    """The nearest checkout of this project or git work tree at or above ``start``, or None."""
    here = Path(start).expanduser().resolve()
    for folder in (here, *here.parents):
        if is_checkout(folder) or (folder / ".git").exists():
            return folder
    return None


def leaderboard_root(out: str | os.PathLike[str]) -> Path:
    """Root of the entries written under the leaderboard folder ``out`` (module docstring)."""
    return repository_root(out) or Path(out).expanduser().resolve().parent


def entry_root(entry_file: str | os.PathLike[str]) -> Path:
    """Root of the entry file ``<out>/<env>/<name>.json``: paths it stores are relative to it."""
    return leaderboard_root(Path(entry_file).expanduser().resolve().parent.parent)


def default_root() -> Path:
    """Root for specs parsed outside an entry: the checkout around the current folder or the package, else the current folder."""
    return checkout_root(Path.cwd()) or checkout_root(repo_root()) or Path.cwd()


def shipped_leaderboards() -> Path | None:
    """The ``leaderboards/`` folder of the checkout around the current folder (or of the package), if any."""
    root = checkout_root(Path.cwd()) or checkout_root(repo_root())
    return None if root is None or not (root / "leaderboards").is_dir() else root / "leaderboards"


def portable_path(path: str | os.PathLike[str], root: str | os.PathLike[str]) -> str:
    """``path`` relative to ``root``, POSIX style; LeaderboardError when it lies outside ``root``."""
    absolute = Path(path).expanduser().resolve()
    base = Path(root).expanduser().resolve()
    try:
        return absolute.relative_to(base).as_posix()
    except ValueError:
        raise LeaderboardError(
            f"{absolute} is outside {base}, the folder that the entry's paths are relative to: "
            "move it under that folder (e.g. into runs/), or write the entry with an --out outside any checkout, above it"
        ) from None


def resolve_portable(path: str, root: str | os.PathLike[str]) -> Path:
    """Inverse of :func:`portable_path`: a stored path resolved against ``root``."""
    p = Path(path).expanduser()
    return p if p.is_absolute() else Path(root).expanduser().resolve() / p


def _relative(path: str, root: Path) -> str:
    return Path(os.path.relpath(Path(path).expanduser().resolve(), root)).as_posix()


def scrub_paths(value: object, root: str | os.PathLike[str] | None = None) -> object:
    """Copy of a JSON-like value with every absolute path string made relative to ``root``.

    Used on user-given training details, which often hold log folders, checkpoint paths or
    policy specs (``sb3:ALGO:/abs/model.zip``); ``root`` defaults to :func:`default_root`.
    """
    base = Path(root).expanduser().resolve() if root is not None else default_root()
    if isinstance(value, dict):
        return {str(k): scrub_paths(v, base) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [scrub_paths(v, base) for v in value]
    if isinstance(value, str) and "\n" not in value:
        if os.path.isabs(value):
            return _relative(value, base)
        m = _SPEC_WITH_PATH.match(value)
        if m and os.path.isabs(m.group(2)):  # a policy spec such as sb3:PPO:/abs/model.zip
            return m.group(1) + _relative(m.group(2), base)
    return value
