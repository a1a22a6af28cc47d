"""Speed of the twin (not a test: wall-clock depends on the machine). Prints the figures side by side and writes
them to runs/bench.json (docs/speed.md explains them and the targets of issue 12).

1. 60 s of simulated time with the hold-still controller on the boat (compiled kernel), and the same model stepped
   bare with ``mujoco.mj_step(m, d, n)`` (no Python per step): their real-time factors and ratio (target >= 0.75).
   The reference kernel (TwinConfig(kernel="python")) is timed too, for the ratio the compilation bought.
2. The thesis stack (filterpy Kalman) and its complementary variant, 60 s boat, one core (targets >= 60x, >= 120x).
3. A sweep of boat runs with the thesis stack, hold baselines included, on all cores through the CLI's batch
   (``--seeds 0-N --jobs cores``); ``sweep_1000_s`` extrapolates it linearly to 1000 seeds x 60 s (target < 600 s),
   and the JSON says from what (``sweep_measured``).
4. The per-component budget of the thesis run (ms of wall time per simulated second).
The compiled kernel's first call (loading numba's on-disk cache, or compiling it into a fresh one) is timed apart
(``first_call_s``) and kept out of 1-3.

Run: .venv/bin/python bench/bench_realtime.py [--quick]
"""
from __future__ import annotations

import json
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

import mujoco

from controllers.core.interface import HoldController
from scenarios.loader import load
from twin.cli import main as cli_main
from twin.run import run, twin_config
from twin.loop.twin import Twin

QUICK = "--quick" in sys.argv
DUR = 10.0 if QUICK else 60.0
SWEEP_SEEDS = 4 if QUICK else 20


def rtf(sim_s: float, wall_s: float) -> float:
    return sim_s / wall_s


def hold_rtf(cfg, s, kernel: str) -> float:
    twin = Twin(cfg if kernel == cfg.kernel else twin_config(s, {"kernel": kernel}), s.make_base(), seed=0)
    t0 = time.perf_counter()
    twin.run(HoldController(), DUR)
    return rtf(DUR, time.perf_counter() - t0)


def budget(controller: str, dur: float) -> dict[str, float]:
    """ms of wall time per simulated second, per component of the loop (wrappers cost ~1 us per call)."""
    import twin.loop.controller_port as CP
    import twin.loop.kernel as K
    import twin.loop.parts as P
    import twin.loop.recorder as R
    import twin.loop.twin as T
    acc: dict[str, float] = defaultdict(float)
    saved = []

    def wrap(obj, name, label):
        f = getattr(obj, name)
        saved.append((obj, name, f))

        def w(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                acc[label] += time.perf_counter() - t0
        setattr(obj, name, w)

    for obj, name, label in ((K, "substeps", "physics kernel (compiled)"), (CP.ControllerPort, "step", "controller"),
                             (P.ImuPart, "read", "MPU-6050 model (per tick)"),
                             (P.BaseServoPart, "before_tick", "base references + feed-forward"),
                             (P.DrivePart, "before_tick", "TMC4361A ramp plans"),
                             (R.Recorder, "tick", "recorder (per tick)"), (R.Recorder, "finish", "recorder finish"),
                             (T.Twin, "_check_stable", "stability check")):
        wrap(obj, name, label)
    try:
        r = run("boat", controller, duration_s=dur, baseline=False)
    finally:
        for obj, name, f in saved:
            setattr(obj, name, f)
    total = r.metrics["wall_s"]
    out = {k: 1e3 * v / dur for k, v in sorted(acc.items(), key=lambda x: -x[1])}
    out["rest of the loop (Python per tick)"] = 1e3 * (total - sum(acc.values())) / dur
    out["total"] = 1e3 * total / dur
    return out


def main() -> None:
    s = load("boat")
    cfg = twin_config(s, {})
    res: dict = {"duration_s": DUR, "kernel": cfg.kernel, "cpu_count": os.cpu_count()}

    t0 = time.perf_counter()
    Twin(cfg, s.make_base(), seed=0).run(HoldController(), 0.1)     # numba: load (or compile) the kernel
    res["first_call_s"] = time.perf_counter() - t0

    res["hold_rtf"] = hold_rtf(cfg, s, cfg.kernel)
    bare = Twin(cfg, s.make_base(), seed=0)
    n = int(DUR / cfg.model.loop.physics_dt_s)
    t0 = time.perf_counter()
    mujoco.mj_step(bare.m, bare.d, n)
    res["bare_rtf"] = rtf(DUR, time.perf_counter() - t0)
    res["hold_over_bare"] = res["hold_rtf"] / res["bare_rtf"]
    res["hold_python_kernel_rtf"] = hold_rtf(cfg, s, "python")
    print(f"[1] hold, {DUR:.0f} s boat: {res['hold_rtf']:6.1f}x real time | bare mj_step: {res['bare_rtf']:6.1f}x | "
          f"hold/bare = {res['hold_over_bare']:.2f} (target >= 0.75) | python kernel: "
          f"{res['hold_python_kernel_rtf']:.1f}x | kernel first call {res['first_call_s']:.2f} s")

    for key, ctrl, target in (("thesis_rtf", "thesis", 60), ("complementary_rtf", "thesis-complementary", 120)):
        r = run("boat", ctrl, duration_s=DUR, baseline=False)
        res[key] = r.metrics["realtime_factor"]
        print(f"[2] {ctrl}, {DUR:.0f} s boat, one core: {res[key]:6.1f}x real time  (target >= {target}x)")

    jobs = os.cpu_count() or 1
    t0 = time.perf_counter()
    cli_main(["run", "boat", "--duration", str(DUR), "--seeds", f"0-{SWEEP_SEEDS - 1}", "--jobs", str(jobs),
              "--out", "runs/bench-batch"])
    wall = time.perf_counter() - t0
    res["sweep_measured"] = {"seeds": SWEEP_SEEDS, "duration_s": DUR, "jobs": jobs, "wall_s": wall}
    res["sweep_1000_s"] = wall * (1000 / SWEEP_SEEDS) * (60.0 / DUR)
    print(f"[3] {SWEEP_SEEDS} seeds x {DUR:.0f} s (thesis + hold baseline) on {jobs} cores: {wall:.1f} s wall -> "
          f"1000 seeds x 60 s: {res['sweep_1000_s']:.0f} s extrapolated (target < 600 s)")

    res["thesis_budget_ms_per_sim_s"] = b = budget("thesis", min(DUR, 20.0))
    print("[4] thesis run, ms of wall time per simulated second:")
    for k, v in b.items():
        print(f"      {k:36s} {v:7.2f}")
    Path("runs").mkdir(exist_ok=True)
    Path("runs/bench.json").write_text(json.dumps(res, indent=2) + "\n")
    print("-> runs/bench.json")


if __name__ == "__main__":
    main()
