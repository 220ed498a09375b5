"""The CUDA backend against the CPU engine.

Without a GPU (CI) these tests run under numba-cuda's simulator, which ``tests/conftest.py``
switches on unless ``NUMBA_ENABLE_CUDASIM`` is set: the kernels' Python source then runs one
thread per simulated CUDA thread, so the scenes are tiny (N = 8, four steps, three
realizations). With ``NUMBA_ENABLE_CUDASIM=0`` on a machine with a GPU the same tests run on the
device. The tolerances are the issue's: float64 without noise 1e-12 relative, with noise 1e-10,
float32 1e-5 (relative to the largest value of each variable); under the simulator the results
must even be equal bit for bit, since it executes the same operations in the same order.
``tests/cuda_ptx.py`` compiles every kernel with the real CUDA compiler (no device needed).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numba
import numpy as np
import pytest

pytest.importorskip("numba_cuda", reason="the CUDA backend needs numba-cuda (pip install 'membrane_nb[cuda]')")

from numba import cuda  # noqa: E402  (a global: the simulator swaps it for its own inside kernels)

import membrane_nb as mnb  # noqa: E402
from membrane_nb.engine import DivergenceError, Ensemble  # noqa: E402
from membrane_nb.params import SceneError  # noqa: E402
from membrane_nb.scene import load_scene  # noqa: E402

from .conftest import tiny_scene  # noqa: E402

K = pytest.importorskip("membrane_nb.cuda.kernels")

SIMULATOR = bool(numba.config.ENABLE_CUDASIM)
# the simulator's threads do uint64 hash arithmetic on NumPy scalars, which warns on wrap-around
pytestmark = pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")

EVERY_OBSERVABLE = {
    "row_velocity": {"times": [0.2, 0.4]},
    "order_parameter": {"times": [0.0, 0.4]},
    "traction": {"layers": [1, 2], "times": [0.4]},
    "snapshot": {"times": [0.4]},
    "velocity_correlation": {"rows": [1, 6], "times": [0.4], "max_lag": 3},
    "network": True,
    "final_state": True,
}

# integrator, precision, model keys: both drives, noise or none, per-bond or uniform stiffness
# and rest length, free or fixed far edge
CASES = {
    "euler-f64-ldm-quiet": ("euler", "float64", {"drive": "ldm", "sigma": 0.0, "kappa": [0.25, 0.75], "epsilon": 0.1}),
    "heun-f64-ldm-quiet-uniform": ("heun", "float64", {"drive": "ldm", "sigma": 0.0, "kappa": 0.5}),
    "euler-f64-pm-noise": ("euler", "float64", {"drive": "pm", "xi": 3.0, "sigma": 0.2, "kappa": [0.25, 0.75]}),
    "heun-f64-pm-noise-eps": (
        "heun",
        "float64",
        {"drive": "pm", "xi": 3.0, "sigma": 0.2, "kappa": [0.1, 0.9], "epsilon": 0.15},
    ),
    "euler-f64-ldm-noise-fixed": (
        "euler",
        "float64",
        {"drive": "ldm", "sigma": 0.1, "kappa": 0.5, "epsilon": 0.1, "far_edge": "fixed"},
    ),
    "euler-f32-pm-noise": ("euler", "float32", {"drive": "pm", "xi": 3.0, "sigma": 0.2, "kappa": [0.25, 0.75]}),
    "heun-f32-ldm-noise-eps": ("heun", "float32", {"drive": "ldm", "sigma": 0.1, "kappa": 0.5, "epsilon": 0.1}),
    "heun-f32-pm-noise-fixed": (
        "heun",
        "float32",
        {"drive": "pm", "xi": 2.0, "sigma": 0.2, "kappa": [0.25, 0.75], "far_edge": "fixed"},
    ),
}


def _scene(integrator, precision, model, backend="cpu", realizations=3, piv=False):
    observe = EVERY_OBSERVABLE
    if piv:  # PIV over 0.2: every velocity observation at t >= 0.2
        observe = dict(observe, velocity="piv", piv_interval=0.2, order_parameter={"times": [0.2, 0.4]})
    return {
        "model": {"N": 8, "delta": 0.05, **model},
        "run": {
            "t_end": 0.4,
            "dt": 0.1,
            "integrator": integrator,
            "precision": precision,
            "realizations": realizations,
            "seed": 5,
            "backend": backend,
        },
        "observe": observe,
    }


def _tolerance(precision, model):
    if precision == "float32":
        return 1e-5
    return 1e-12 if model.get("sigma", 0.0) == 0.0 else 1e-10


def _assert_close(gpu, cpu, tol):
    assert set(gpu.data_vars) == set(cpu.data_vars)
    for name in cpu.data_vars:
        a, b = gpu[name].values, cpu[name].values
        assert a.shape == b.shape and a.dtype == b.dtype, name
        if a.dtype.kind != "f":
            np.testing.assert_array_equal(a, b, err_msg=name)
            continue
        assert np.isfinite(b).any(), name
        scale = np.nanmax(np.abs(b)) or 1.0
        np.testing.assert_allclose(a, b, rtol=tol, atol=tol * scale, equal_nan=True, err_msg=name)
        if SIMULATOR:
            np.testing.assert_array_equal(a, b, err_msg=f"{name}: the simulator runs the CPU's operations")


def _check_device(ds):
    assert ds.attrs["backend"] == "cuda"
    if SIMULATOR:
        assert ds.attrs["device_name"] == "CUDA simulator (numba-cuda)"
    else:
        assert ds.attrs["device_name"] and "simulator" not in ds.attrs["device_name"]


@pytest.mark.parametrize("case", list(CASES))
def test_every_observable_matches_the_cpu_engine(case):
    integrator, precision, model = CASES[case]
    piv = case == "heun-f32-ldm-noise-eps"  # PIV velocities: start states saved on the way
    cpu = mnb.run(_scene(integrator, precision, model, piv=piv), include_timing=False)
    gpu = mnb.run(_scene(integrator, precision, model, backend="cuda", piv=piv), include_timing=False)
    assert len(cpu.data_vars) == 14  # every observable, with its coordinates-like variables
    _assert_close(gpu, cpu, _tolerance(precision, model))
    assert cpu.attrs["backend"] == "cpu" and "device_name" not in cpu.attrs
    _check_device(gpu)
    assert gpu.attrs["velocity_definition"].startswith("piv" if piv else "drift")


@pytest.mark.parametrize("case", ["heun-f64-pm-noise-eps", "euler-f32-pm-noise"])
def test_blocks_that_do_not_hold_every_realization_give_the_same_run(case):
    from membrane_nb.cuda.backend import attach

    integrator, precision, model = CASES[case]
    cpu = Ensemble(load_scene(_scene(integrator, precision, model))).run()
    ens = Ensemble(load_scene(_scene(integrator, precision, model, backend="cuda")))
    device = attach(ens.state, block=2)  # three realizations in blocks of 2 and 1
    assert device.blocks == [(0, 2), (2, 3)] and not device.resident
    gpu = ens.run()
    tol = _tolerance(precision, model)
    for var in cpu.data:
        a, b = gpu.data[var], cpu.data[var]
        np.testing.assert_allclose(a, b, rtol=tol, atol=tol * (np.nanmax(np.abs(b)) or 1.0), err_msg=var)
        if SIMULATOR:
            np.testing.assert_array_equal(a, b, err_msg=var)


def test_a_checkpoint_of_a_device_run_resumes_to_the_same_result(tmp_path):
    integrator, precision, model = CASES["heun-f64-pm-noise-eps"]
    sc = load_scene(_scene(integrator, precision, model, backend="cuda"))
    straight = Ensemble(sc).run()
    first = Ensemble(sc)
    first.run(stop_step=3)  # observations at t = 0 and 0.2 are recorded, then the run stops
    first.save_checkpoint(tmp_path / "ck.npz")
    again = Ensemble(sc)
    again.load_checkpoint(tmp_path / "ck.npz")
    assert again.step == 3
    resumed = again.run()
    for var in straight.data:
        np.testing.assert_array_equal(resumed.data[var], straight.data[var], err_msg=var)


def test_blocks_are_sized_from_the_free_device_memory(monkeypatch):
    from membrane_nb.cuda import backend

    state = Ensemble(load_scene(_scene("heun", "float64", {"kappa": [0.25, 0.75], "epsilon": 0.1}))).state
    N = 8
    # per realization: u, u* and the new u (2 N^2 float64 each), kappa and rest (2 (N - 1) N each), status, key
    need = 3 * 2 * N * N * 8 + 2 * 2 * (N - 1) * N * 8 + 16
    assert backend.bytes_per_realization(state) == need
    ctx = cuda.current_context()
    monkeypatch.setattr(type(ctx), "get_memory_info", lambda self: (2.6 * need, 4 * need))
    assert backend.DeviceState(state).blocks == [(0, 2), (2, 3)]  # 80 % of 2.6 realizations' worth: 2
    monkeypatch.setattr(type(ctx), "get_memory_info", lambda self: (need, 4 * need))
    with pytest.raises(SceneError, match=r"^run.backend: one realization of N = 8 needs .* GiB of device memory"):
        backend.DeviceState(state)


def test_the_device_max_has_the_cpu_rule_for_nan_and_signed_zeros():
    """numba-cuda's max would be libdevice's fmax (the non-NaN operand); the force law uses the CPU's rule."""
    import math

    cpu_max = numba.njit(lambda a, b: max(a, b))
    for a, b in [
        (math.nan, 1.0),
        (1.0, math.nan),
        (-0.0, 0.0),
        (0.0, -0.0),
        (1.0, 2.0),
        (2.0, 1.0),
        (math.inf, math.nan),
    ]:
        x, y = K._max_as_on_the_cpu(a, b), cpu_max(a, b)
        assert (math.isnan(x) and math.isnan(y)) or (x == y and math.copysign(1, x) == math.copysign(1, y)), (a, b)


def test_a_sweep_runs_unchanged_on_the_device(tmp_path):
    import xarray as xr

    from membrane_nb.sweep import run_sweep
    from membrane_nb.sweep.config import parse_sweep

    def sweep(backend):
        over = {
            "model.N": 8,
            "model.drive": "pm",
            "model.sigma": 0.2,
            "run.t_end": 0.4,
            "run.dt": 0.1,
            "run.realizations": 2,
            "run.backend": backend,
            "observe.row_velocity.times": [0.4],
            "observe.order_parameter.every": 0.2,
            "observe.traction": {"layers": [1, 2], "times": [0.4]},
        }
        cfg = parse_sweep({"scene": "demo", "set": over, "grid": {"xi": [2.0, 5.0]}})
        return xr.open_dataset(run_sweep(cfg, tmp_path / backend, progress=False)).load()

    cpu, gpu = sweep("cpu"), sweep("cuda")
    assert cpu.attrs["backend"] == "cpu" and gpu.attrs["backend"] == "cuda"  # point files: also device_name
    floats = [n for n in cpu.data_vars if cpu[n].dtype.kind == "f" and not n.startswith("timing")]
    assert {"order_parameter", "traction"} <= set(floats)
    for name in floats:
        np.testing.assert_allclose(gpu[name].values, cpu[name].values, rtol=1e-10, atol=1e-12, err_msg=name)


def test_noise_normals_are_the_cpu_engine_bits():
    """The device functions of counter_rng give the CPU's normals bit for bit, in a kernel."""
    from membrane_nb.kernels.counter_rng import normal_pair

    @K._kernel  # as the engine's kernels: no link-time optimisation, launched without FMA
    def normals(keys, steps, N, out):
        i = cuda.grid(1)
        if i < keys.shape[0]:
            z0, z1 = K._noise(keys[i], steps[i], i % N, (i * 7) % N, N)
            out[i, 0] = z0
            out[i, 1] = z1

    rng = np.random.default_rng(3)
    n, N = 64, 128
    keys = rng.integers(0, 2**63, n, dtype=np.uint64)
    steps = rng.integers(0, 2**40, n, dtype=np.int64)  # counters far beyond 2**32
    out = cuda.device_array((n, 2), np.float32)
    K.launch(normals, n, cuda.to_device(keys), cuda.to_device(steps), N, out)
    out = out.copy_to_host()
    with np.errstate(over="ignore"):
        expected = np.array(
            [
                normal_pair(keys[i], np.uint64(steps[i]) * np.uint64(N * N) + np.uint64((i % N) * N + (i * 7) % N))
                for i in range(n)
            ],
            np.float32,
        )
    assert np.array_equal(out.view(np.int32), expected.view(np.int32))


def test_ctrl_c_during_the_launches_takes_effect_after_the_chunk():
    """SIGINT between two launches: the chunk completes (as a CPU chunk does), then KeyboardInterrupt."""
    import signal

    integrator, precision, model = CASES["heun-f64-pm-noise-eps"]
    cpu = Ensemble(load_scene(_scene(integrator, precision, model)))
    cpu.advance(4)
    ens = Ensemble(load_scene(_scene(integrator, precision, model, backend="cuda")))
    device = ens.state.device
    launches = []

    def launch(kernel, cells, *args):
        launches.append(kernel)
        if len(launches) == 3:
            os.kill(os.getpid(), signal.SIGINT)
        return K.launch(kernel, cells, *args)

    device._launch = launch
    # Ctrl-C's usual handler, also where this process was started with SIGINT ignored (nohup, &)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            ens.advance(4)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert len(launches) == 8  # predictor and corrector of all four steps ran first
    device.pull(ens.state)
    np.testing.assert_array_equal(ens.state.u, cpu.state.u)


@pytest.mark.parametrize("integrator", ["euler", "heun"])
def test_divergence_is_reported_at_the_same_step(integrator):
    over = {
        "model.kappa": 1.0,
        "model.sigma": 0.0,
        "run.dt": 12.5,
        "run.t_end": 5000.0,
        "run.allow_unstable_dt": True,
        "run.realizations": 2,
        "run.integrator": integrator,
    }
    messages = []
    for backend in ("cpu", "cuda"):
        ens = Ensemble(tiny_scene(**over, **{"run.backend": backend}))
        with pytest.raises(DivergenceError) as err:
            ens.advance(40)
        messages.append(str(err.value))
        status = ens.status.copy()
    assert messages[0] == messages[1]
    assert (status >= 0).all()


def test_bad_backend_and_missing_pieces_are_one_line_errors(monkeypatch):
    with pytest.raises(SceneError, match=r"^run.backend: must be one of cpu, cuda, got 'gpu'$"):
        tiny_scene(**{"run.backend": "gpu"})
    from membrane_nb.cuda import backend

    monkeypatch.setitem(sys.modules, "numba_cuda", None)  # as if numba-cuda were not installed
    with pytest.raises(SceneError, match=r"^run.backend: cuda needs numba-cuda: pip install 'membrane_nb\[cuda\]'$"):
        Ensemble(tiny_scene(**{"run.backend": "cuda"}))
    monkeypatch.delitem(sys.modules, "numba_cuda")
    from numba import cuda

    monkeypatch.setattr(cuda, "is_available", lambda: False)
    with pytest.raises(SceneError, match=r"^run.backend: cuda found no usable CUDA device"):
        backend.attach(Ensemble(tiny_scene()).state)


def test_cli_without_a_device_says_so_in_one_line(tmp_path):
    env = {**os.environ, "NUMBA_ENABLE_CUDASIM": "0"}
    out = tmp_path / "run.nc"
    p = subprocess.run(
        [sys.executable, "-m", "membrane_nb", "run", "demo", "-o", str(out)]
        + ["--set", "run.backend=cuda", "--set", "model.N=8"],
        capture_output=True,
        text=True,
        env=env,
    )
    if p.returncode == 0:
        pytest.skip("a CUDA device is present")
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "run.backend: cuda found no usable CUDA device" in lines[0], p.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_import_membrane_nb_does_not_load_the_backend():
    code = (
        "import sys, membrane_nb; "
        "print(sorted(m for m in sys.modules if m.startswith(('membrane_nb.cuda', 'numba.cuda'))))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert p.stdout.strip() == "[]"


def test_every_kernel_compiles_for_the_device_without_fused_multiply_adds():
    """The real CUDA compiler (NVVM) on every kernel: no device needed, but the CUDA 12 toolkit."""
    p = subprocess.run([sys.executable, "-m", "tests.cuda_ptx"], capture_output=True, text=True)
    if "NvvmSupportError" in p.stderr or "libNVVM cannot be found" in p.stderr + p.stdout:
        pytest.skip("numba-cuda without the CUDA toolkit (pip install 'membrane_nb[cuda]')")
    assert p.returncode == 0, p.stdout + p.stderr
    lines = p.stdout.splitlines()
    assert len(lines) == 16 and all(line.endswith(" lto=False fma=0 unrounded=0 fmax=0") for line in lines), p.stdout
    # the count sees contractions: NVVM's default contracts the float32 Box-Muller polynomials
    c = subprocess.run([sys.executable, "-m", "tests.cuda_ptx", "--contract"], capture_output=True, text=True)
    assert c.returncode == 0, c.stdout + c.stderr
    counts = dict(kv.split("=") for kv in c.stdout.split()[-4:])
    assert counts["lto"] == "True" and int(counts["fma"]) > 0 and int(counts["unrounded"]) > 0, c.stdout


def test_gpu_benchmark_refuses_the_simulator_and_a_missing_device():
    script = os.path.join(os.path.dirname(__file__), os.pardir, "benchmarks", "gpu.py")
    for sim, expected in (("1", "simulator, whose timings mean nothing"), ("0", "no usable CUDA device")):
        p = subprocess.run(
            [sys.executable, script, "--quick"],
            capture_output=True,
            text=True,
            env={**os.environ, "NUMBA_ENABLE_CUDASIM": sim},
        )
        if sim == "0" and p.returncode == 0:
            continue  # a device is present: the benchmark ran
        assert p.returncode == 2 and expected in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
