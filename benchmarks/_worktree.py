"""A commit of this repository checked out beside the working tree, for side-by-side comparisons.

Used by ``same_results.py``, ``speed_vs_rev.py`` and ``scene_times.py``.
"""

from __future__ import annotations

import contextlib
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def checkout(rev: str, into: Path):
    """Check ``rev`` out into the new folder ``into`` (a detached git worktree), removed on exit.

    A ``rev`` that names no commit stops the script with a one-line message, before anything
    is created.
    """
    ok = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}"],
        capture_output=True,
    )
    if ok.returncode != 0:
        raise SystemExit(f"--rev {rev}: not a commit of {ROOT}")
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(into), rev], check=True, capture_output=True
    )
    try:
        yield into
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(into)], check=False)
