"""Where the cold compilation of the Euler kernel goes: numba's own timers, empty cache.

    .venv/bin/python benchmarks/compile_breakdown.py

Runs the first ``advance`` of a small LDM scene in a fresh process with an empty numba cache
and prints, for ``advance_euler`` (the parallel driver) and ``euler_one`` (one step of one
realization, compiled as its callee), the seconds numba spent holding its compiler lock
(everything) and its LLVM lock (code generation and optimisation). The rest is numba's own
front end: type inference and the ``inline="always"`` inlining of the helpers.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

_CODE = """
import json, time
t0 = time.perf_counter()
import membrane_nb.bench as b
from membrane_nb.kernels import step
t1 = time.perf_counter()
e = b.Ensemble(b.bench_scene(N=16))
t2 = time.perf_counter()
e.advance(1)
t3 = time.perf_counter()
names = ("advance_euler", "euler_one")
timers = {n: list(getattr(step, n).get_metadata().values())[0]["timers"] for n in names}
print(json.dumps({"import": t1 - t0, "ensemble": t2 - t1, "first_advance": t3 - t2, "timers": timers}))
"""


def main() -> None:
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = subprocess.run([sys.executable, "-c", _CODE], capture_output=True, text=True, env=env, check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    t = r["timers"]
    one, drv = t["euler_one"], t["advance_euler"]
    print(
        f"import {r['import']:.2f} s, building the ensemble {r['ensemble']:.2f} s, "
        f"first advance {r['first_advance']:.2f} s"
    )
    print(
        f"euler_one: {one['compiler_lock']:.2f} s, of which LLVM {one['llvm_lock']:.2f} s "
        f"and numba's front end {one['compiler_lock'] - one['llvm_lock']:.2f} s"
    )
    own, own_llvm = drv["compiler_lock"] - one["compiler_lock"], drv["llvm_lock"] - one["llvm_lock"]
    print(f"advance_euler beyond euler_one: {own:.2f} s, of which LLVM {own_llvm:.2f} s")


if __name__ == "__main__":
    main()
