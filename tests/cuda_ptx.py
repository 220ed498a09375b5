"""Compile every CUDA kernel to PTX without a GPU, and count fused multiply-adds.

``python -m tests.cuda_ptx`` needs numba-cuda with the CUDA 12 toolkit (``membrane_nb[cuda]``:
NVVM and libdevice), but no driver and no device: numba-cuda asks the current device only for
its compute capability, which is given here as 9.0 (an H100). Each kernel is built as its
dispatcher builds it before the first launch (its own target options, within ``without_fma``),
and the PTX that goes to the assembler is searched for ``fma`` instructions and for multiplies
and adds without ``.rn``, which ptxas may still fuse. One line per kernel,
``<kernel> <precision> <kappa> <rest> lto=<bool> fma=<count> unrounded=<count> fmax=<count>``
(``fmax``: float max instructions, which return the other operand of a NaN); exit 1 if any
kernel failed to compile. With ``--contract`` it builds the float32 Euler kernel the way
numba-cuda would by default (NVVM's ``-fma=1``, link-time optimisation by nvJitLink): the counts
are then not zero, so the check can see a contraction.
``tests/test_cuda.py`` runs it: the simulator runs the kernels' Python source and cannot find
what the CUDA compiler rejects, nor whether it contracted a multiply and an add.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import types

os.environ["NUMBA_ENABLE_CUDASIM"] = "0"
FMA = re.compile(r"^\s*fma\.", re.M)  # a PTX fused multiply-add instruction
FMAX = re.compile(r"^\s*max\.(?:\w+\.)?f(?:32|64)\s", re.M)  # libdevice's fmax: drops a NaN
LOOSE = re.compile(r"^\s*(?:mul|add|sub)\.f(?:32|64)\s", re.M)  # no .rn: ptxas may fuse it into an FMA


def main(argv: list[str]) -> int:
    """``--contract``: compile only the float32 Euler kernel, with NVVM's default contraction."""
    contract = "--contract" in argv
    import numba.cuda.codegen as codegen
    import numba.cuda.dispatcher as dispatcher

    # the device numba-cuda would ask for its compute capability: an H100's, 9.0
    dispatcher.get_current_device = lambda: types.SimpleNamespace(compute_capability=(9, 0))
    codegen.CUDACodeLibrary._ensure_cc = lambda self, cc: (9, 0, "a") if cc is None else cc
    from numba import types as nt

    from membrane_nb.cuda import kernels as K

    failed = 0
    for dt in (nt.float64, nt.float32):
        a4 = dt[:, :, :, ::1]
        row = dt[::1]
        for kap_array, rest_array in ((True, True), (False, False), (True, False)):
            ks = K.kernels(kap_array, rest_array)
            kap = a4 if kap_array else dt
            rest = a4 if rest_array else dt
            common = (row, row, nt.int64, nt.int64, nt.uint64[::1], nt.int64)
            sigs = {
                "euler": (a4, a4, kap, rest, *common, dt, dt, dt, dt, nt.int64[::1]),
                "heun_predict": (a4, a4, kap, rest, *common, dt, dt, dt, nt.int64[::1]),
                "heun_correct": (a4, a4, a4, kap, rest, *common, dt, dt, dt, dt, nt.int64[::1]),
                "forces": (a4, kap, rest, dt, dt, a4),
            }
            if contract:
                if dt != nt.float32 or not (kap_array and rest_array):
                    continue
                sigs = {"euler": sigs["euler"]}
            elif not (kap_array and rest_array):
                sigs = {"euler": sigs["euler"], "forces": sigs["forces"]}
            for name, sig in sigs.items():
                label = f"{name} {dt} {'array' if kap_array else 'scalar'} {'array' if rest_array else 'scalar'}"
                kernel = getattr(ks, name)
                options = dict(kernel.targetoptions)
                if contract:
                    options["lto"] = True  # numba-cuda's default where nvJitLink is installed
                try:
                    # the kernel as its dispatcher builds it at the first launch (compile_for)
                    with contextlib.nullcontext() if contract else K.without_fma():
                        built = dispatcher._Kernel(kernel.py_func, sig, **options)
                    lib = built._codelibrary
                    lto = bool(lib._lto)
                    ptx = lib.get_lto_ptx() if lto else lib.get_asm_str()
                except Exception as exc:  # report every kernel, then fail
                    print(f"{label} failed: {type(exc).__name__}: {str(exc).splitlines()[0]}")
                    failed += 1
                    continue
                counts = (
                    f"fma={len(FMA.findall(ptx))} unrounded={len(LOOSE.findall(ptx))} fmax={len(FMAX.findall(ptx))}"
                )
                print(f"{label} lto={lto} {counts}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
