"""Where a dataset came from: the project's version, the git commit of its source tree (where it
is a git checkout), and the installed versions of what an episode's bits depend on."""

from __future__ import annotations

import subprocess
from importlib import metadata
from pathlib import Path

import berry_env

SOURCE_ROOT = Path(berry_env.__file__).resolve().parents[1]
"""The folder that holds the ``berry_env`` package: the repository root in a checkout."""

PINNED_PACKAGES = ("berry_env", "gymnasium", "numpy", "pybullet")
"""The distributions whose versions an episode's bits depend on (``constraints.txt`` pins the
last three); a dataset lists their versions as its Minari ``requirements``."""


def project_version() -> str:
    """berry_env's version: the installed distribution's, else the package's ``__version__``."""
    try:
        return metadata.version("berry_env")
    except metadata.PackageNotFoundError:
        return berry_env.__version__


def _git(*args: str) -> str | None:
    """``git args`` run in :data:`SOURCE_ROOT`: its stripped output, or None where git is missing,
    fails or takes more than 10 s."""
    try:
        proc = subprocess.run(["git", "-C", str(SOURCE_ROOT), *args], capture_output=True, text=True, timeout=10,
                              check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() if proc.returncode == 0 else None


def git_commit() -> str | None:
    """The commit the source tree is at (40 hex digits), or None where it is not a git checkout."""
    if not (SOURCE_ROOT / ".git").exists():
        return None
    commit = _git("rev-parse", "HEAD")
    return commit if commit and len(commit) == 40 else None


def git_dirty() -> bool | None:
    """Whether tracked files of the source tree differ from its commit; None where it is not a git
    checkout."""
    if git_commit() is None:
        return None
    status = _git("status", "--porcelain", "--untracked-files=no")
    return None if status is None else bool(status)


def requirements() -> list[str]:
    """``name==version`` of each of :data:`PINNED_PACKAGES` that is installed (berry_env's version
    from the package where it is not installed as a distribution)."""
    pins = []
    for name in PINNED_PACKAGES:
        try:
            pins.append(f"{name}=={metadata.version(name)}")
        except metadata.PackageNotFoundError:
            if name == "berry_env":
                pins.append(f"berry_env=={berry_env.__version__}")
    return pins


__all__ = ["PINNED_PACKAGES", "SOURCE_ROOT", "git_commit", "git_dirty", "project_version", "requirements"]
