"""How often does Ctrl-C leave ``over_realizations`` while a pool block still runs?

Each try runs two blocks on two threads; the pool's block sends SIGINT to the process at once,
sleeps 2 ms and records that it finished. A correct ``over_realizations`` raises
KeyboardInterrupt only after that block finished, every time. Before the fix in
``threads._signals_after`` this printed 8 failures in 300 tries on 2 cores (and the process
once hung at exit); after it, 0.

    python benchmarks/signal_race.py [TRIES]
"""

from __future__ import annotations

import os
import signal
import sys
import time

from membrane_nb.threads import over_realizations


def main(tries: int = 300) -> int:
    signal.signal(signal.SIGINT, signal.default_int_handler)  # also when started in the background
    failures = 0
    for _ in range(tries):
        done = []

        def kernel(r0, r1, done=done):
            if r0 > 0:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.002)
                done.append(r0)

        try:
            over_realizations(kernel, 2, threads=2)
            failures += 1  # the interruption was lost
        except KeyboardInterrupt:
            failures += done != [1]  # returned before the pool's block finished
    print(f"{failures} of {tries} tries left before the pool's block finished or lost the interruption")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 300))
