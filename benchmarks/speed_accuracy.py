"""Speed against accuracy: the error of each knob setting against a converged reference, and its cost.

    python benchmarks/speed_accuracy.py [--out docs]

Writes docs/speed_accuracy.json, docs/speed_accuracy_table.md and docs/speed_accuracy_pareto.png.
Scaled-down versions of the figure scenes (N = 64, t = 300) keep the whole study to a few minutes
on 2 cores. The reference is float64, Heun, dt = 0.02, with the same realizations (common random
numbers: the disorder and initial kicks are the same at every setting; only the boundary noise
path changes with dt). Errors are relative to the reference value's scale; the statistical error of
R realizations is the standard error over realizations.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from membrane_nb.engine import Ensemble
from membrane_nb.scene import load_scene

N, T, R = 64, 300.0, 8


def base(kind: str) -> dict:
    model = {"N": N, "kappa": [0.25, 0.75], "sigma": 0.2, "delta": 0.025, "drive": "ldm"}
    obs = {
        "order_parameter": {"times": [30.0 * k for k in range(1, 11)]},
        "row_velocity": {"times": [T]},
        "traction": {"layers": [19], "times": [T]},
    }
    if kind == "swirls":
        model["delta"] = 0.45
        obs = {"velocity_correlation": {"rows": [24, 56], "times": [T], "max_lag": 8}}
    return {"model": model, "run": {"t_end": T, "dt": 0.1, "realizations": R, "seed": 11}, "observe": obs}


def observables(data: dict) -> dict:
    out = {}
    if "order_parameter" in data:
        out["Phi(t)"] = data["order_parameter"].mean(axis=0)
    if "row_velocity" in data:
        out["V_X rows 10, 20"] = data["row_velocity"][:, -1, [10, 20]].mean(axis=0)
    if "traction" in data:
        tx = data["traction"][:, -1, 0, :, 0].ravel()
        d = tx - tx.mean()
        out["T_X layer 19: mean, std, kurtosis"] = np.array(
            [tx.mean(), tx.std(), (d**4).mean() / (d**2).mean() ** 2 - 3]
        )
    if "velocity_correlation" in data:
        out["C_vv diag_p"] = data["velocity_correlation"][-1, 1]
    return out


def run(raw: dict) -> tuple[dict, float]:
    t0 = time.perf_counter()
    res = Ensemble(load_scene(raw)).run()
    return observables(res.data), time.perf_counter() - t0


def rel_error(x, ref) -> float:
    return float(np.linalg.norm(np.asarray(x) - ref) / max(np.linalg.norm(ref), 1e-300))


def settings(kind: str):
    for dt in (0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 10 / 3):
        for integ in ("euler", "heun"):
            yield {"knob": "dt/integrator", "dt": dt, "integrator": integ}
    for prec in ("float32",):
        yield {"knob": "precision", "dt": 0.1, "integrator": "euler", "precision": prec}
    yield {"knob": "velocity", "dt": 0.1, "integrator": "euler", "velocity": "piv"}
    for r in (2, 4):
        yield {"knob": "realizations", "dt": 0.1, "integrator": "euler", "realizations": r}
    if kind == "ldm":
        yield {"knob": "lattice size", "dt": 0.1, "integrator": "euler", "N": 32}


def apply(raw: dict, s: dict) -> dict:
    raw = json.loads(json.dumps(raw))
    raw["run"]["dt"] = s["dt"]
    raw["run"]["integrator"] = s["integrator"]
    if "precision" in s:
        raw["run"]["precision"] = s["precision"]
    if "realizations" in s:
        raw["run"]["realizations"] = s["realizations"]
    if "velocity" in s:
        raw["observe"]["velocity"] = "piv"
        raw["observe"]["piv_interval"] = 1.0
    if "N" in s:
        raw["model"]["N"] = s["N"]
        if "traction" in raw["observe"]:
            raw["observe"]["traction"]["layers"] = [19]
    if s["dt"] > 10 / 3 - 1e-9:
        raw["run"]["t_end"] = round(T / s["dt"]) * s["dt"]
    return raw


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs")
    args = p.parse_args(argv)
    out = Path(args.out)
    rows = []
    for kind in ("ldm", "swirls"):
        raw = base(kind)
        ref_raw = apply(raw, {"dt": 0.02, "integrator": "heun"})
        ref, ref_cost = run(ref_raw)
        # statistical error of the R-realization mean, from the spread over realizations
        res = Ensemble(load_scene(ref_raw)).run().data
        for s in settings(kind):
            r = apply(raw, s)
            if abs(r["run"]["t_end"] - T) > 1e-9:
                continue  # dt does not divide t_end
            if s.get("N") == 32 and kind == "ldm":
                r["observe"] = {
                    "order_parameter": {"times": [30.0 * k for k in range(1, 11)]},
                    "row_velocity": {"times": [T]},
                }
            try:
                obs, cost = run(r)
            except Exception as exc:  # a setting may be unstable: record, do not stop the study
                rows.append({"scene": kind, **s, "error": str(exc)[:120]})
                continue
            for name, val in obs.items():
                rows.append(
                    {"scene": kind, **s, "observable": name, "rel_error": rel_error(val, ref[name]), "seconds": cost}
                )
            print(rows[-1], flush=True)
        if "order_parameter" in res:
            sem = res["order_parameter"].std(axis=0, ddof=1) / np.sqrt(res["order_parameter"].shape[0])
            rows.append(
                {
                    "scene": kind,
                    "knob": "statistics",
                    "observable": "Phi(t)",
                    "rel_error": float(np.linalg.norm(sem) / np.linalg.norm(ref["Phi(t)"])),
                    "seconds": ref_cost,
                    "note": f"standard error of the mean of R = {R}",
                }
            )
    (out / "speed_accuracy.json").write_text(json.dumps(rows, indent=1))
    lines = [
        "# Speed against accuracy: every measurement",
        "",
        "| scene | knob | setting | observable | relative error | seconds |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "error" in r:
            lines.append(
                f"| {r['scene']} | {r['knob']} | dt {r['dt']:g}, {r['integrator']} | - | failed: {r['error']} | - |"
            )
            continue
        setting = ", ".join(
            f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}"
            for k, v in r.items()
            if k in ("dt", "integrator", "precision", "realizations", "velocity", "N")
        )
        if r["knob"] == "statistics":
            setting = r["note"]
        lines.append(
            f"| {r['scene']} | {r['knob']} | {setting} | {r['observable']} | {r['rel_error']:.2g} | "
            f"{r['seconds']:.2f} |"
        )
    (out / "speed_accuracy_table.md").write_text("\n".join(lines) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    obs_names = sorted({r["observable"] for r in rows if "observable" in r})
    fig, axes = plt.subplots(1, len(obs_names), figsize=(3.2 * len(obs_names), 3), squeeze=False)
    for ax, name in zip(axes[0], obs_names, strict=True):
        for integ, mk in (("euler", "o"), ("heun", "s")):
            sel = [
                r
                for r in rows
                if r.get("observable") == name and r["knob"] == "dt/integrator" and r["integrator"] == integ
            ]
            ax.loglog([r["seconds"] for r in sel], [max(r["rel_error"], 1e-8) for r in sel], mk + "-", label=integ)
        stat = [r for r in rows if r.get("observable") == name and r["knob"] == "statistics"]
        for r in stat:
            ax.axhline(r["rel_error"], color="gray", ls=":", label="statistical (R = 8)")
        ax.set_title(name, fontsize=8)
        ax.set_xlabel("wall seconds")
        ax.set_ylabel("relative error")
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(out / "speed_accuracy_pareto.png", dpi=100)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
