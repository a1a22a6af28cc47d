"""The shaker with the pointing swept over the whole tilt range in 10° steps (issue 10 §4).

For each desired pitch in -90°, -80°, ..., +20° (the tilt joint's range, twin/plant/params.py) on `shakespear`:
LOS error RMS of every controller and of the held-still camera (the run's own baseline: the camera held at the
desired pointing's start angles), and the attenuation. The target: never worse than holding still, never worse
than the thesis stack. Prints a Markdown table and writes runs/bench_tilt_sweep.json.

    .venv/bin/python bench/bench_tilt_sweep.py                         # seed 0, 30 s, predictive + thesis
    .venv/bin/python bench/bench_tilt_sweep.py --controllers predictive,thesis,oracle --duration 60 --seed 1
"""
from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

PITCHES_DEG = tuple(range(-90, 21, 10))


def scenario_at(pitch_deg: float, name: str = "shakespear"):
    """The built-in scenario with the desired pitch (and the start tilt) set to ``pitch_deg``."""
    from dataclasses import replace

    from controllers.core.units import DEG
    from scenarios.loader import load
    s = load(name)
    d = s.desired_euler_rad
    return replace(s, desired_euler_rad=(d[0], pitch_deg * DEG, d[2]), initial_tilt_rad=pitch_deg * DEG)


def _one(job):
    scenario, controller, pitch_deg, seed, duration = job
    from twin.run import run
    try:
        m = run(scenario_at(pitch_deg, scenario), controller, duration_s=duration, seed=seed).metrics
    except Exception as e:  # an unstable run is a row of the table, not a crash of the bench
        return job, {"error": f"{type(e).__name__}: {e}"}
    return job, {"los_deg": m["los_error_deg"]["rms"], "hold_deg": m["los_error_hold_deg"]["rms"],
                 "jitter_deg": m["los_jitter_deg"]["rms"], "attenuation_db": m["attenuation_db"],
                 "lost_steps": (m["pan"]["lost_steps"] or 0) + (m["tilt"]["lost_steps"] or 0)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="shakespear")
    ap.add_argument("--controllers", default="predictive,thesis")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    a = ap.parse_args(argv)
    ctrls = a.controllers.split(",")
    jobs = [(a.scenario, c, p, a.seed, a.duration) for p in PITCHES_DEG for c in ctrls]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=a.jobs) as ex:
        res = dict(ex.map(_one, jobs))
    print(f"{a.scenario}, seed {a.seed}, {a.duration:g} s, {len(jobs)} runs in {time.perf_counter() - t0:.0f} s\n")
    print("| desired pitch [deg] | held still LOS [deg] | " + " | ".join(f"{c} LOS [deg] / att. [dB]" for c in ctrls)
          + " |")
    print("|---" * (2 + len(ctrls)) + "|")
    rows = []
    for p in PITCHES_DEG:
        r = {c: res[(a.scenario, c, p, a.seed, a.duration)] for c in ctrls}
        hold = next((v["hold_deg"] for v in r.values() if "hold_deg" in v), float("nan"))
        cells = [f"{v['los_deg']:.3f} / {v['attenuation_db']:.1f}" + (f" ({v['lost_steps']} lost)" if v["lost_steps"]
                 else "") if "error" not in v else v["error"][:40] for v in r.values()]
        print(f"| {p:+d} | {hold:.3f} | " + " | ".join(cells) + " |")
        rows.append({"pitch_deg": p, "hold_deg": hold, **r})
    out = Path("runs/bench_tilt_sweep.json")
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"scenario": a.scenario, "seed": a.seed, "duration_s": a.duration, "rows": rows},
                              indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
