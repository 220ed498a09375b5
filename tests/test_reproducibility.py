"""One seed, one dataset: across thread counts, JIT on/off, batching, restarts."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from membrane_nb.engine import Ensemble

from .conftest import tiny_scene

SCENE = {
    "model": {"N": 6, "drive": "pm", "xi": 3.0, "sigma": 0.2, "kappa": [0.25, 0.75], "epsilon": 0.2, "delta": 0.1},
    "run": {"t_end": 2.0, "dt": 0.1, "realizations": 3, "seed": 99},
    "observe": {
        "row_velocity": {"times": [1.0, 2.0]},
        "order_parameter": {"every": 0.5},
        "traction": {"layers": [1, 2], "times": [2.0]},
        "velocity_correlation": {"rows": [1, 4], "times": [2.0], "max_lag": 3},
        "snapshot": {"times": [2.0]},
        "network": True,
    },
}

_SCRIPT = """
import json, sys
import numpy as np
import membrane_nb
scene = json.loads(sys.argv[1]); over = json.loads(sys.argv[2])
ds = membrane_nb.run(scene, over, include_timing=False)
import threading
from membrane_nb import threads
# the pool starts a thread only when a block is submitted to it: a thread of it means two ran
pool = [t.name for t in threading.enumerate() if t.name.startswith(threads._PREFIX)]
np.savez(sys.argv[3], **{k: ds[k].values for k in ds.data_vars}, _pool_threads=np.array(len(pool)),
         _n_threads=np.array(threads.n_threads()))
"""


def _run_in_subprocess(tmp_path, name, env_extra, overrides):
    out = tmp_path / f"{name}.npz"
    env = {**os.environ, **env_extra}
    subprocess.run(
        [sys.executable, "-c", _SCRIPT, json.dumps(SCENE), json.dumps(overrides), str(out)],
        check=True,
        env=env,
        timeout=600,
    )
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


def _assert_same(a, b):
    a = {k: v for k, v in a.items() if not k.startswith("_")}
    b = {k: v for k, v in b.items() if not k.startswith("_")}
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("integrator", ["euler", "heun"])
def test_bitwise_identical_on_one_and_two_threads(tmp_path, integrator):
    over = {"run.integrator": integrator, "model.N": 12, "run.realizations": 5}
    one = _run_in_subprocess(tmp_path, "t1", {"NUMBA_NUM_THREADS": "1"}, over)
    two = _run_in_subprocess(tmp_path, "t2", {"NUMBA_NUM_THREADS": "2"}, over)
    assert (int(one["_n_threads"]), int(one["_pool_threads"])) == (1, 0)  # one thread did everything
    assert (int(two["_n_threads"]), int(two["_pool_threads"])) == (2, 1)  # a second thread really ran
    _assert_same(one, two)


@pytest.mark.parametrize("integrator,precision", [("euler", "float64"), ("heun", "float32")])
def test_bitwise_identical_with_jit_on_and_off(tmp_path, integrator, precision):
    over = {"run.integrator": integrator, "run.precision": precision}
    on = _run_in_subprocess(tmp_path, "on", {}, over)
    off = _run_in_subprocess(tmp_path, "off", {"NUMBA_DISABLE_JIT": "1"}, over)
    _assert_same(on, off)


def test_realization_is_the_same_alone_or_in_a_batch():
    batch = Ensemble(tiny_scene(**{"run.realizations": 4, "model.drive": "pm"}))
    alone = Ensemble(tiny_scene(**{"run.realizations": 1, "run.first_realization": 2, "model.drive": "pm"}))
    batch.advance(30)
    alone.advance(30)
    np.testing.assert_array_equal(batch.u[2], alone.u[0])
    assert not np.array_equal(batch.u[1], batch.u[2])


@pytest.mark.parametrize("integrator", ["euler", "heun"])
def test_continued_from_checkpoint_equals_uninterrupted(tmp_path, integrator):
    sc = tiny_scene(
        **{
            "run.t_end": 3.0,
            "run.integrator": integrator,
            "model.drive": "pm",
            "observe.order_parameter.every": 0.5,
            "observe.snapshot.times": [1.0, 3.0],
        }
    )
    full = Ensemble(sc).run()
    ck = tmp_path / "state.npz"
    first = Ensemble(sc)
    first.run(stop_step=13)  # stop between observation times, after some were recorded
    assert first.step == 13 and len(first.observer.times["order_parameter"]) == 3
    first.save_checkpoint(ck)
    resumed = Ensemble(sc)
    resumed.load_checkpoint(ck)
    assert resumed.step == 13
    res = resumed.run()
    assert full.data.keys() == res.data.keys()
    for k in full.data:
        np.testing.assert_array_equal(full.data[k], res.data[k], err_msg=k)
    for k in full.times:
        np.testing.assert_array_equal(full.times[k], res.times[k])


def test_different_seeds_differ_and_same_seed_repeats():
    a = Ensemble(tiny_scene(**{"run.seed": 1}))
    b = Ensemble(tiny_scene(**{"run.seed": 1}))
    c = Ensemble(tiny_scene(**{"run.seed": 2}))
    for e in (a, b, c):
        e.advance(20)
    np.testing.assert_array_equal(a.u, b.u)
    assert not np.allclose(a.u, c.u)
    assert not np.array_equal(a.kappa, c.kappa)


def _checkpoint_at_step_6(tmp_path):
    """A tiny scene, the check-point of its run stopped at step 6, and that file's arrays."""
    sc = tiny_scene(**{"observe.row_velocity.times": [0.5, 1.0]})
    first = Ensemble(sc)
    first.run(stop_step=6)
    path = tmp_path / "state.npz"
    first.save_checkpoint(path)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    return sc, path, arrays


def test_a_checkpoint_with_records_this_version_does_not_know_is_refused(tmp_path):
    sc, path, arrays = _checkpoint_at_step_6(tmp_path)
    old = {("rec:vx_row" if k == "rec:row_velocity" else k): v for k, v in arrays.items()}
    np.savez(tmp_path / "old.npz", **old)  # as written before the renames
    with pytest.raises(ValueError, match=r"does not know \(vx_row\)"):
        Ensemble(sc).load_checkpoint(tmp_path / "old.npz")
    again = Ensemble(sc)
    again.load_checkpoint(path)
    assert again.run(progress=True).data["row_velocity"].shape == (2, 2, 8)  # a tqdm bar, as before


def test_a_truncated_foreign_or_mismatched_checkpoint_is_refused_and_nothing_is_loaded(tmp_path):
    from membrane_nb import checkpoint

    sc, good, arrays = _checkpoint_at_step_6(tmp_path)
    cases = {
        "truncated": good.read_bytes()[: good.stat().st_size // 2],
        "not a check-point": b"not a zip file at all",
    }
    for name, data in cases.items():
        (tmp_path / f"{name}.npz").write_bytes(data)
    np.savez(tmp_path / "foreign.npz", x=np.zeros(3))
    np.savez(tmp_path / "version.npz", **{**arrays, "version": np.array("0.0.1")})
    np.savez(tmp_path / "layout.npz", **{**arrays, "u": arrays["u"].astype(np.float32)})
    np.savez(tmp_path / "scene.npz", **{**arrays, "scene_text": np.array("model: {N: 9}\n")})
    expected = {
        "truncated": "not a readable check-point",
        "not a check-point": "not a readable check-point",
        "foreign": "not a check-point of format membrane_nb-checkpoint-1",
        "version": "written by membrane_nb 0.0.1",
        "layout": "state float32",
        "scene": "belongs to a different scene",
    }
    for name, message in expected.items():
        fresh = Ensemble(sc)
        before = fresh.u.copy()
        with pytest.raises(checkpoint.CheckpointError, match=message) as exc:
            fresh.load_checkpoint(tmp_path / f"{name}.npz")
        assert "\n" not in str(exc.value) and str(tmp_path / f"{name}.npz") in str(exc.value)
        assert fresh.step == 0 and np.array_equal(fresh.u, before)  # nothing was applied
