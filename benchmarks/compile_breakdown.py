"""Where the cold compilation of the Euler kernel goes: numba's own timers, empty cache.

    .venv/bin/python benchmarks/compile_breakdown.py

Runs the first ``advance`` of a small LDM scene in a fresh process with an empty numba cache and
prints:

- the seconds of the import, of building the ensemble (the disorder kernels) and of the first
  advance;
- for ``advance_euler``, the seconds numba spent holding its compiler lock (everything, callees
  included) and its LLVM lock (code generation and optimisation); the rest is numba's front end
  (type inference, the ``inline="always"`` inlining of the row-level helpers, lowering);
- every compile unit of the first advance (one per function and signature, numba's
  ``numba:compile`` events) with its inclusive seconds.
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
from numba.core import event

units, starts = [], {}

class Listener(event.Listener):
    def on_start(self, ev):
        starts[id(ev.data["dispatcher"]), str(ev.data["args"])] = time.perf_counter()

    def on_end(self, ev):
        key = id(ev.data["dispatcher"]), str(ev.data["args"])
        name = ev.data["dispatcher"].py_func.__qualname__.split(".<locals>")[0]
        units.append((name, time.perf_counter() - starts.pop(key)))

event.register("numba:compile", Listener())
import membrane_nb.bench as b
from membrane_nb.kernels import step
t1 = time.perf_counter()
e = b.init_state(b.bench_scene(N=16))
t2 = time.perf_counter()
n_before = len(units)
b.advance(e, 1)
t3 = time.perf_counter()
timers = list(step.advance_euler.get_metadata().values())[0]["timers"]
print(json.dumps({"import": t1 - t0, "ensemble": t2 - t1, "first_advance": t3 - t2,
                  "timers": timers, "units": units[n_before:]}))
"""


def main() -> None:
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = subprocess.run([sys.executable, "-c", _CODE], capture_output=True, text=True, env=env, check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    t = r["timers"]
    print(
        f"import {r['import']:.2f} s, building the ensemble {r['ensemble']:.2f} s, "
        f"first advance {r['first_advance']:.2f} s"
    )
    print(
        f"advance_euler (callees included): {t['compiler_lock']:.2f} s, of which LLVM {t['llvm_lock']:.2f} s "
        f"and numba's front end {t['compiler_lock'] - t['llvm_lock']:.2f} s"
    )
    units = r["units"]
    print(f"{len(units)} compile units in the first advance (inclusive seconds; callees nest inside callers):")
    for name, sec in sorted(units, key=lambda u: -u[1]):
        print(f"  {sec:5.2f}  {name}")


if __name__ == "__main__":
    main()
