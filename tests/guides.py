"""Run the code blocks of the Markdown guides the way a reader would paste them.

``python -m tests.guides docs/tutorial.md [more pages]`` runs the pages one after the other and
prints each block's outcome; ``tests/test_docs.py`` runs every page. Each page runs in a fresh
folder that holds a link ``.venv`` to the running interpreter's environment and a copy of
``sweeps/`` and ``docs/examples/``, so ``.venv/bin/membrane-nb ...`` and ``sweeps/tiny.yaml`` mean
there what they mean in a checkout. Within a page the blocks run in order:

- ``python``: executed in one namespace per page (matplotlib draws off screen);
- ``sh``: each line run by bash (a failing line fails the block);
- ``yaml``: parsed; with ``<!-- as file: NAME -->`` on the line above it is also written to NAME;
- any other block (``text``, diagrams without a language) is output, not code, and is not run.

A block that must not run (a placeholder file name, a cluster address, a run of minutes) has
``<!-- not run: REASON -->`` on the line above it; the reason is required.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
# the guides a user reads and pastes from; the generated references (scenes.md, observables.md)
# and the measured tables hold no code blocks
PAGES = (
    "README.md",
    "docs/tutorial.md",
    "docs/sweeps.md",
    "docs/reading.md",
    "docs/examples.md",
    "docs/reproduction.md",
    "docs/speed_accuracy.md",
    "docs/performance.md",
    "docs/architecture.md",
    "docs/testing.md",
    "docs/model.md",
)
MARK = re.compile(r"^<!--\s*(not run|as file):\s*(.*?)\s*-->$")
RUN = ("python", "sh")


@dataclass
class Block:
    page: str
    line: int  # of the opening fence, 1-based
    lang: str
    code: str
    mark: str | None = None  # "not run" or "as file"
    arg: str = ""

    @property
    def where(self) -> str:
        return f"{self.page}:{self.line}"


def blocks(page: str) -> list[Block]:
    """The fenced code blocks of ``page`` (relative to the repository), with their markers."""
    lines = (ROOT / page).read_text().splitlines()
    out, i = [], 0
    while i < len(lines):
        m = re.match(r"^```\s*([\w+-]*)\s*$", lines[i])
        if not m:
            i += 1
            continue
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        b = Block(page, i + 1, m.group(1), "\n".join(lines[i + 1 : j]) + "\n")
        mark = MARK.match(lines[i - 1].strip()) if i > 0 else None
        if mark:
            b.mark, b.arg = mark.group(1), mark.group(2)
        out.append(b)
        i = j + 1
    return out


def _workdir() -> Path:
    d = Path(tempfile.mkdtemp(prefix="guide-"))
    (d / ".venv").symlink_to(Path(sys.prefix))
    shutil.copytree(ROOT / "sweeps", d / "sweeps")
    shutil.copytree(ROOT / "docs" / "examples", d / "docs" / "examples")
    return d


def user_env() -> dict[str, str]:
    """The environment a guide's ``sh`` lines run in: a user's (no CUDA simulator), figures off screen."""
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(ROOT)}
    env.pop("NUMBA_ENABLE_CUDASIM", None)  # the guides' commands run as a user's would
    return env


def run_block(b: Block, namespace: dict, env: dict[str, str], timeout: float | None = None) -> bool:
    """Run one block in the current folder; False for a block that is output, not code.

    ``yaml`` is parsed (and written to its file when marked ``as file``), ``python`` runs in
    ``namespace`` with matplotlib off screen, each ``sh`` line runs in bash with ``env`` (at most
    ``timeout`` seconds). Raises what the block raised; a failing ``sh`` line is a RuntimeError.
    """
    if b.lang == "yaml":
        yaml.safe_load(b.code)
        if b.mark == "as file":
            Path(b.arg).write_text(b.code)
    elif b.lang == "python":
        import matplotlib

        matplotlib.use("Agg")
        exec(compile(b.code, b.where, "exec"), namespace)
        import matplotlib.pyplot as plt

        plt.close("all")
    elif b.lang == "sh":
        for cmd in (c for c in b.code.splitlines() if c.strip() and not c.lstrip().startswith("#")):
            p = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, env=env, timeout=timeout)
            if p.returncode != 0:
                raise RuntimeError(f"`{cmd}` exited {p.returncode}: {(p.stderr or p.stdout).strip()[-400:]}")
    else:
        return False  # output or a diagram
    return True


def run_page(page: str, log=print) -> list[tuple[Block, str]]:
    """Run the blocks of ``page``; returns (block, problem) for each block that failed or lacks a reason."""
    problems = []
    work = _workdir()
    env = user_env()
    namespace: dict = {"__name__": "__guide__"}
    cwd = os.getcwd()
    os.chdir(work)
    try:
        for b in blocks(page):
            t0 = time.perf_counter()
            if b.mark == "not run":
                if not b.arg:
                    problems.append((b, "marked not run without a reason"))
                log(f"{b.where} {b.lang}: not run ({b.arg})")
                continue
            try:
                if not run_block(b, namespace, env):
                    continue
            except Exception as exc:  # every failing block is reported, then the page fails
                problems.append((b, f"{type(exc).__name__}: {exc}"))
                log(f"{b.where} {b.lang}: FAILED {type(exc).__name__}: {exc}")
                continue
            log(f"{b.where} {b.lang}: ok ({time.perf_counter() - t0:.1f} s)")
    finally:
        os.chdir(cwd)
        shutil.rmtree(work, ignore_errors=True)
    return problems


def main(argv: list[str]) -> int:
    failed = 0
    for page in argv or PAGES:
        failed += len(run_page(page))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
