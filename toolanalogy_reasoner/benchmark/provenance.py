"""Which code produced a benchmark row: the git commit of the installed source tree."""

from __future__ import annotations

import functools
import pathlib
import subprocess

__all__ = ["source_commit"]

_PACKAGES = ("toolanalogy_envs", "toolanalogy_reasoner")


@functools.cache
def source_commit() -> str | None:
    """The short commit hash of the checkout the packages run from, or None.

    ``"+dirty"`` is appended when the packages' files differ from that commit (uncommitted
    edits), so such a row is never taken for the commit's result. None when the packages
    are not in a git checkout (an installed wheel) or git is not available.
    """
    root = pathlib.Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short=7", "HEAD"],
                              capture_output=True, text=True, timeout=10, check=True)
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--",
                                 *_PACKAGES], capture_output=True, text=True, timeout=10,
                                check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    commit = head.stdout.strip()
    if not commit:
        return None
    return commit + ("+dirty" if status.stdout.strip() else "")
