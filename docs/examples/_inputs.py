"""Small inputs for the examples: a sweep, a finite-size sweep and the figure scenes' runs, scaled down.

The documentation site (docs/conf.py) runs the examples as notebooks on these, and the tests
(tests/test_docs.py) run reproduction_numbers.py on ``runs``. They take seconds, not the minutes of
the full-size inputs, so their numbers and figures show what the examples print and draw, not the
paper's values (those are in docs/reproduction.md).

    python docs/examples/_inputs.py DIR    # writes DIR/sweep, DIR/finite-size, DIR/runs; prints the settings

The printed lines set the variables the examples read (``export`` them, or prefix a command).
Not an example itself: the site does not show it, and the tests do not run it as a notebook.
"""

from __future__ import annotations

import io
import shlex
import sys
from contextlib import redirect_stdout
from pathlib import Path

import yaml

from membrane_nb.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[2]
SMALL = {"model.N": 16, "run.realizations": 2}
# the figure scenes that reproduction_numbers.py reads, with the observation times and rows their runs fit in
RUNS: dict[str, dict] = {
    **{name: {"run.t_end": 100, "observe.row_velocity.times": [50, 100]} for name in ("fig2-ldm", "fig2-pm")},
    **{
        name: {
            "run.t_end": 50,
            "observe.traction.layers": [4, 5],
            "observe.traction.times": [50],
            "observe.row_velocity.times": [50],
        }
        for name in ("fig3-homogeneous", "fig3-heterogeneous", "fig4-eps015", "fig4-eps045")
    },
    "fig5-swirls": {
        "run.t_end": 100,
        "observe.velocity_correlation.rows": [4, 11],
        "observe.velocity_correlation.times": [50, 100],
        "observe.velocity_correlation.max_lag": 4,
        "observe.snapshot.times": [100],
    },
}


def _cli(*args: str) -> None:
    with redirect_stdout(io.StringIO()):  # the summaries the commands print
        code = cli_main([*args])
    if code != 0:
        raise RuntimeError(f"membrane-nb {shlex.join(args)} exited {code}")


def _sweep(config: dict, out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    _cli("sweep", str(out / "sweep.yaml"), "-o", str(out), "--no-progress")
    return out / "sweep.nc"


def sweep(out: Path) -> Path:
    """sweeps/tiny.yaml at N = 16 with 2 realizations: ``out/sweep.nc`` (for sweep_analysis.py)."""
    config = yaml.safe_load((ROOT / "sweeps" / "tiny.yaml").read_text())
    config["set"].update(SMALL)
    return _sweep(config, out)


def finite_size(out: Path) -> Path:
    """sweeps/finite-size.yaml at N = 8 to 24, 2 realizations, t = 60: ``out/sweep.nc`` (for finite_size.py)."""
    config = yaml.safe_load((ROOT / "sweeps" / "finite-size.yaml").read_text())
    config["set"].update({"run.t_end": 60, "run.realizations": 2, "observe.row_velocity.times": [60]})
    config["grid"] = {"N": [8, 12, 16, 24]}
    return _sweep(config, out)


def runs(out: Path) -> Path:
    """The figure scenes of ``make reproduce`` at N = 16, 2 realizations, t <= 100: ``out/<scene>.nc``."""
    out.mkdir(parents=True, exist_ok=True)
    for name, overrides in RUNS.items():
        sets = [f"{k}={yaml.safe_dump(v, default_flow_style=True).strip()}" for k, v in {**SMALL, **overrides}.items()]
        _cli("run", name, "-o", str(out / f"{name}.nc"), "--force", "--no-progress", *(f"--set={s}" for s in sets))
    return out


def make_all(folder: Path) -> dict[str, str]:
    """Every input under ``folder``; the environment variables that point the examples at them."""
    folder = Path(folder).resolve()
    return {
        "MEMBRANE_NB_SWEEP": str(sweep(folder / "sweep")),
        "MEMBRANE_NB_FINITE_SIZE": str(finite_size(folder / "finite-size")),
        "MEMBRANE_NB_RUNS": str(runs(folder / "runs")),
    }


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(f"usage: python {sys.argv[0]} DIR")
    for key, value in make_all(Path(sys.argv[1])).items():
        print(f"{key}={shlex.quote(value)}")
