"""Every controller on the stabilization scenarios: tele image motion, LOS jitter, LOS error, attenuation, lost steps.

Mean over seeds (each seed is its own sea and sensor draw, scenarios/seeding.py). Prints a Markdown table and writes
runs/bench_stabilizers.json. A controller with a power-on self-calibration (predictive) runs it first, on a still
base before the scenario (twin/run.py); the last column is its duration (not in the statistics window). Not a test: it measures; tests/regression/test_performance.py asserts the targets.

    .venv/bin/python bench/bench_stabilizers.py                       # seeds 0-4, 60 s (about 15 min on 2 cores)
    .venv/bin/python bench/bench_stabilizers.py --seeds 0 --duration 30 --scenarios boat-abeam,shakespear
    .venv/bin/python bench/bench_stabilizers.py --eis --scenarios boat-abeam,boat,boat-vibrating --controllers predictive
    # --eis adds the EIS columns (docs/eis.md): tele image motion after the crop, saturated frames (tele), horizon
    # roll after the crop rotation, tele blur; --set KEY=VALUE (repeatable) passes overrides, e.g.
    # --set controller.mid_ranging=true --set eis.margin_fraction=0.15
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

CONTROLLERS = ("thesis", "thesis-ff", "thesis-cascade", "predictive", "oracle")
SCENARIOS = ("still", "boat", "boat-abeam", "shakespear", "robot-arm", "boat-look-down", "boat-nadir")


def _one(job):
    scenario, controller, seed, duration, eis, overrides = job
    from twin.run import run
    try:
        m = run(scenario, controller, duration_s=duration, seed=seed, eis=True if eis else None,
                overrides=dict(overrides)).metrics
    except Exception as e:  # an unstable run is a result of the table, not a crash of the bench
        return job, {"error": f"{type(e).__name__}: {e}"}
    cal = m.get("calibration") or {}
    out = {"tele_px": m["image_motion_px"]["tele"]["rms"], "jitter_deg": m["los_jitter_deg"]["rms"],
           "los_deg": m["los_error_deg"]["rms"], "attenuation_db": m["attenuation_db"],
           "lost_steps": (m["pan"]["lost_steps"] or 0) + (m["tilt"]["lost_steps"] or 0),
           "roll_deg": (m["roll_error_deg"] or {}).get("rms"),
           "calibration_s": cal.get("still_s") if cal.get("applied") else None}
    if m.get("image_motion_eis_px"):
        mu = m["eis_margin_used"]["tele"]
        out.update(tele_eis_px=m["image_motion_eis_px"]["tele"]["rms"],
                   saturated_pct=100.0 * mu["saturated_frames"] / max(mu["frames"], 1), margin_p95=mu["p95"],
                   roll_eis_deg=m["horizon_roll_eis_deg"]["rms"], blur_px=m["blur_tele_px"]["rms"])
    return job, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-4")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--eis", action="store_true", help="run the EIS too and add its columns")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="an override for every run")
    a = ap.parse_args(argv)
    from controllers.core.overrides import parse_assignment
    overrides = tuple(parse_assignment(x) for x in a.set)
    lo, _, hi = a.seeds.partition("-")
    seeds = list(range(int(lo), int(hi or lo) + 1))
    scen, ctrls = a.scenarios.split(","), a.controllers.split(",")
    jobs = [(s, c, k, a.duration, a.eis, overrides) for s in scen for c in ctrls for k in seeds]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=a.jobs) as ex:
        results = dict(ex.map(_one, jobs))
    wall = time.perf_counter() - t0
    rows = {}
    print(f"{len(jobs)} runs of {a.duration:g} s (seeds {a.seeds}) in {wall:.0f} s on {a.jobs} processes\n")
    eis_keys = ("tele_eis_px", "saturated_pct", "margin_p95", "roll_deg", "roll_eis_deg", "blur_px") if a.eis else ()
    print("| scenario | controller | tele image motion [px/frame] | LOS jitter [deg] | LOS rms [deg] | "
          "attenuation [dB] | lost steps | power-on calibration [s] |" + (" tele +EIS [px/frame] | tele saturated [%] | "
                                                "tele margin used p95 | horizon roll [deg] | +EIS [deg] | tele blur [px] |"
                                                if a.eis else ""))
    print("|---|---|---|---|---|---|---|---|" + "---|" * len(eis_keys))
    for s in scen:
        for c in ctrls:
            rs = [results[(s, c, k, a.duration, a.eis, overrides)] for k in seeds]
            errs = [r["error"] for r in rs if "error" in r]
            ok = [r for r in rs if "error" not in r]
            mean = {k: float(np.mean([r[k] for r in ok if r[k] is not None]))
                    if any(r.get(k) is not None for r in ok) else None
                    for k in ("tele_px", "jitter_deg", "los_deg", "attenuation_db", "lost_steps", "calibration_s")
                    + eis_keys}
            rows[f"{s}/{c}"] = {"mean": mean, "errors": errs, "n": len(ok)}
            f = lambda x, nd: "-" if x is None or not np.isfinite(x) else f"{x:.{nd}f}"  # noqa: E731
            note = f" ({len(errs)} failed: {errs[0][:60]})" if errs else ""
            print(f"| `{s}` | {c} | {f(mean['tele_px'], 1)} | {f(mean['jitter_deg'], 3)} | {f(mean['los_deg'], 3)} "
                  f"| {f(mean['attenuation_db'], 1)} | {f(mean['lost_steps'], 0)} | {f(mean['calibration_s'], 1)}"
                  f"{note} |" + "".join(f" {f(mean[k], 2)} |" for k in eis_keys))
    out = Path("runs")
    out.mkdir(exist_ok=True)
    (out / "bench_stabilizers.json").write_text(json.dumps({"seeds": seeds, "duration_s": a.duration,
                                                             "wall_s": wall, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
