"""Plant each bug of ``tests/mutants/bugs.py`` in a scratch copy and run the suite against it.

    python -m tests.mutants                  # every bug (make mutants)
    python -m tests.mutants spring-sign ...  # some of them
    python -m tests.mutants --list

The copy is the working tree (tracked and untracked, not ignored files) in a temporary folder,
with modification times kept. For each bug the runner applies the edit, runs the bug's
``first`` tests with ``pytest -x``, and, if they pass, the whole suite (``-m "not validate"``)
with ``-x``; then it restores the file. A bug is caught when pytest fails. Before the bugs it
runs every ``first`` test on the unchanged copy: they must pass there, or a "catch" would mean
nothing.

Numba's cache does not track calls between compiled functions, so a bug in
``membrane_nb/kernels/`` runs with an empty cache (a cold compilation, 10 to 60 s); the others
share one cache warmed by the baseline.

Prints a Markdown table (bug, test that caught it, seconds) and writes it with the details to
``out/mutants.json``; exits 1 if a bug survived or did not apply.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .bugs import BUGS, Bug

ROOT = Path(__file__).resolve().parents[2]
FAILED = re.compile(r"^(?:FAILED|ERROR) (\S+)", re.M)


def _files() -> list[str]:
    out = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout
    return [f for f in out.decode().split("\0") if f and (ROOT / f).is_file()]


def _copy(dest: Path) -> None:
    for f in _files():
        target = dest / f
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, target)


def _pytest(work: Path, cache: Path, args: list[str], timeout: float) -> tuple[int, str, float]:
    env = {
        **os.environ,
        "PYTHONPATH": str(work),
        "NUMBA_CACHE_DIR": str(cache),
        "HYPOTHESIS_PROFILE": "ci",
        "PYTHONDONTWRITEBYTECODE": "1",
    }
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", "-m", "not validate", *args]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, timeout=timeout)
        rc, text = proc.returncode, proc.stdout + proc.stderr
    except subprocess.TimeoutExpired as exc:
        rc, text = -1, f"timed out after {timeout:.0f} s\n{exc.stdout or ''}"
    return rc, text, time.perf_counter() - t0


def _caught_by(text: str) -> str:
    m = FAILED.search(text)
    if m:
        return m.group(1)
    if "error" in text.lower():
        return "collection error: " + next((ln for ln in text.splitlines() if "Error" in ln), "?")[:80]
    return "?"


def _check_applies(bug: Bug) -> str | None:
    path = ROOT / bug.file
    if not path.exists():
        return f"{bug.file} does not exist"
    n = path.read_text().count(bug.find)
    return None if n == 1 else f"the text to replace occurs {n} times in {bug.file}"


def run_bug(bug: Bug, work: Path, warm: Path, timeout: float, whole_suite: bool) -> dict:
    path = work / bug.file
    original = path.read_bytes()
    stat = path.stat()
    path.write_text(original.decode().replace(bug.find, bug.replace, 1))
    cold = bug.file.startswith("membrane_nb/kernels/")
    cache = Path(tempfile.mkdtemp(prefix="numba-", dir=work.parent)) if cold else warm
    seconds, stage = 0.0, ""
    try:
        rc = 0
        if bug.first and not whole_suite:
            rc, text, s = _pytest(work, cache, list(bug.first), timeout)
            seconds += s
            stage = "first tests"
        if rc == 0:
            rc, text, s = _pytest(work, cache, [], timeout)
            seconds += s
            stage = "whole suite"
    finally:
        path.write_bytes(original)
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
        if cold:
            shutil.rmtree(cache, ignore_errors=True)
    caught = rc != 0 and rc != -1
    return {
        "bug": bug.name,
        "what": bug.what,
        "file": bug.file,
        "caught": caught,
        "caught_by": _caught_by(text) if caught else ("timed out" if rc == -1 else "SURVIVED"),
        "stage": stage,
        "seconds": round(seconds, 1),
        "cold_numba_cache": cold,
        "tail": "\n".join(text.strip().splitlines()[-6:]),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.mutants", description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", help="bugs to plant (default: all)")
    ap.add_argument("--list", action="store_true", help="list the bugs and exit")
    ap.add_argument("--whole-suite", action="store_true", help="skip the first tests: run the whole suite for each")
    ap.add_argument("--timeout", type=float, default=1200.0, help="seconds per pytest run (default 1200)")
    ap.add_argument("--json", default=str(ROOT / "out" / "mutants.json"), help="where to write the results")
    args = ap.parse_args(argv)
    known = {b.name: b for b in BUGS}
    if args.list:
        for b in BUGS:
            print(f"{b.name:28s} {b.file:34s} {b.what}")
        return 0
    unknown = [n for n in args.names if n not in known]
    if unknown:
        print(f"unknown bug {unknown[0]} (allowed: {', '.join(known)})", file=sys.stderr)
        return 2
    chosen = [known[n] for n in args.names] if args.names else list(BUGS)
    broken = [(b.name, why) for b in chosen if (why := _check_applies(b))]
    if broken:
        for name, why in broken:
            print(f"bug {name} does not apply: {why}", file=sys.stderr)
        return 1
    rows = []
    with tempfile.TemporaryDirectory(prefix="membrane-nb-mutants-") as tmp:
        work, warm = Path(tmp) / "work", Path(tmp) / "numba-warm"
        _copy(work)
        where = subprocess.run(
            [sys.executable, "-c", "import membrane_nb; print(membrane_nb.__file__)"],
            cwd=work,
            env={**os.environ, "PYTHONPATH": str(work)},
            capture_output=True,
            text=True,
        ).stdout.strip()
        if not where.startswith(str(work)):
            print(f"the copy imports membrane_nb from {where}, not from {work}", file=sys.stderr)
            return 1
        first = sorted({t for b in chosen for t in b.first})
        print(f"baseline: {len(first)} first-test targets on the unchanged copy ...", flush=True)
        rc, text, s = _pytest(work, warm, first, args.timeout)
        if rc != 0:
            print(f"the unchanged copy fails its first tests ({s:.0f} s):\n{text[-3000:]}", file=sys.stderr)
            return 1
        print(f"baseline passed in {s:.0f} s", flush=True)
        for bug in chosen:
            row = run_bug(bug, work, warm, args.timeout, args.whole_suite)
            rows.append(row)
            mark = "caught" if row["caught"] else "SURVIVED"
            print(f"{bug.name}: {mark} by {row['caught_by']} ({row['stage']}, {row['seconds']} s)", flush=True)
    print()
    print("| bug | what | caught by | seconds |")
    print("|---|---|---|---|")
    for r in rows:
        by = r["caught_by"] + (" (whole suite)" if r["stage"] == "whole suite" and r["caught"] else "")
        print(f"| `{r['bug']}` | {r['what']} | `{by}` | {r['seconds']:.0f} |")
    survived = [r["bug"] for r in rows if not r["caught"]]
    print(f"\n{len(rows) - len(survived)} of {len(rows)} bugs caught" + (f"; survived: {survived}" if survived else ""))
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"baseline_seconds": round(s, 1), "bugs": rows}, indent=1) + "\n")
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
