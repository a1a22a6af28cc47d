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
import math
import os
import sys
import time
from collections import defaultdict
from contextlib import contextmanager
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


@contextmanager
def timed(targets, acc: dict[str, float]):
    """Wrap each (object, attribute, label) of ``targets`` so that its wall time accumulates in acc[label]; the
    originals are put back on exit (a wrapper costs ~1 us per call)."""
    saved = []

    def wrapper(f, label):
        def w(*a, **k):
            t0 = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                acc[label] += time.perf_counter() - t0
        return w
    try:
        for obj, name, label in targets:
            f = getattr(obj, name)
            saved.append((obj, name, f))
            setattr(obj, name, wrapper(f, label))
        yield acc
    finally:
        for obj, name, f in saved:
            setattr(obj, name, f)


def hold_split(cfg, s) -> tuple[float, float, float]:
    """(whole run, compiled kernel alone, sea) wall seconds of the hold run, best of two. The hold controller runs in
    blocks of ticks (Twin._run_open_loop: kernel.ticks), a tick-by-tick run calls kernel.substeps; the sea is the
    base trajectory's sampling (BaseServoPart._block: the boat's wave components at the 200 Hz nodes), which the
    bare replay does not do."""
    import twin.loop.kernel as K
    import twin.loop.parts as P
    best = None
    for _ in range(2):
        with timed([(K, "substeps", "kernel"), (K, "ticks", "kernel"), (P.BaseServoPart, "_block", "sea")],
                   defaultdict(float)) as acc:
            twin = Twin(cfg, s.make_base(), seed=0)
            t0 = time.perf_counter()
            twin.run(HoldController(), DUR)
            run = (time.perf_counter() - t0, acc["kernel"], acc["sea"])
        best = run if best is None or run[0] < best[0] else best
    return best


def closed_loop_split(controller: str) -> tuple[float, float, float, float]:
    """(whole run, compiled kernel, sea, MPU-6050 model) wall seconds of a closed-loop run on the boat, best of two:
    the kernel, the sea and the sensor model alone bound its real-time factor whatever the rest of the loop costs."""
    import twin.loop.kernel as K
    import twin.loop.parts as P
    best = None
    for _ in range(2):
        with timed([(K, "substeps", "kernel"), (P.BaseServoPart, "_block", "sea"), (P.ImuPart, "read", "imu")],
                   defaultdict(float)) as acc:
            r = run("boat", controller, duration_s=DUR, baseline=False)
            one = (DUR / r.metrics["realtime_factor"], acc["kernel"], acc["sea"], acc["imu"])
        best = one if best is None or one[0] < best[0] else best
    return best


def bare_replay(cfg, s) -> tuple[float, bool]:
    """Bare MuJoCo on the same model AND the same motion: the hold run's per-step ``ctrl`` and ``qfrc_applied``
    (recorded on the reference kernel, bit-identical to the compiled one) replayed by ``mujoco.rollout`` (C, no
    Python per step) from the run's initial state. Returns (wall seconds, final qpos identical to the run's).
    Stepping the model at rest instead (``bare_static_rtf``) flatters bare MuJoCo: its constraint solver then needs
    0 iterations per step, 1.2 on average during the boat run."""
    import numpy as np
    from mujoco import rollout
    twin = Twin(twin_config(s, {"kernel": "python"}), s.make_base(), seed=0)
    m, d = twin.m, twin.d
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state0, spec)
    warm0 = d.qacc_warmstart.copy()
    controls, step = [], twin._step

    def recorded() -> None:
        controls.append(np.concatenate((d.ctrl, d.qfrc_applied)))
        step()
    twin._step = recorded
    twin.run(HoldController(), DUR)
    q_end = d.qpos.copy()
    cspec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_QFRC_APPLIED
    u = np.array(controls)[None]
    d2 = mujoco.MjData(m)
    best, same = math.inf, False
    for _ in range(5):                   # best of five: one replay is ~0.35 s, short enough to catch a VM hiccup
        t0 = time.perf_counter()
        states, _ = rollout.rollout(m, d2, state0[None], u, control_spec=cspec, initial_warmstart=warm0[None])
        best = min(best, time.perf_counter() - t0)
        same = bool(np.array_equal(states[0, -1, 1:1 + m.nq], q_end))   # FULLPHYSICS: time, then qpos
    return best, same


#: inside "controller": filterpy's predict + update per 500 Hz sample (controllers/estimation/fusion.py)
NESTED = "  of which filterpy predict + update"


def budget(controller: str, dur: float) -> dict[str, float]:
    """ms of wall time per simulated second, per component of the loop (wrappers cost ~1 us per call)."""
    import twin.loop.controller_port as CP
    import twin.loop.kernel as K
    import twin.loop.parts as P
    import twin.loop.recorder as R
    import twin.loop.twin as T
    import controllers.estimation.fusion as F
    targets = ((K, "substeps", "physics kernel (compiled)"), (CP.ControllerPort, "step", "controller"),
               (P.ImuPart, "read", "MPU-6050 model (per tick)"),
               (P.BaseServoPart, "before_tick", "base references + feed-forward"),
               (P.DrivePart, "before_tick", "TMC4361A ramp plans"),
               (R.Recorder, "tick", "recorder (per tick)"), (R.Recorder, "finish", "recorder finish"),
               (T.Twin, "_check_stable", "stability check"), (F.RollPitchKalman, "step", NESTED))
    with timed(targets, defaultdict(float)) as acc:
        r = run("boat", controller, duration_s=dur, baseline=False)
    total = r.metrics["wall_s"]
    out = {k: 1e3 * v / dur for k, v in sorted(acc.items(), key=lambda x: -x[1])}
    out["rest of the loop (Python per tick)"] = 1e3 * (total - sum(v for k, v in acc.items() if k != NESTED)) / dur
    out["total"] = 1e3 * total / dur
    return out


def main() -> None:
    s = load("boat")
    cfg = twin_config(s, {})
    res: dict = {"duration_s": DUR, "kernel": cfg.kernel, "cpu_count": os.cpu_count()}

    t0 = time.perf_counter()
    Twin(cfg, s.make_base(), seed=0).run(HoldController(), 0.1)     # numba: load (or compile) the kernel
    res["first_call_s"] = time.perf_counter() - t0

    whole_s, kernel_s, sea_s = hold_split(cfg, s)
    res["hold_rtf"] = rtf(DUR, whole_s)
    res["hold_kernel_only_rtf"] = rtf(DUR, kernel_s)
    res["hold_kernel_and_sea_rtf"] = rtf(DUR, kernel_s + sea_s)
    res["sea_ms_per_sim_s"] = 1e3 * sea_s / DUR
    n_ticks = DUR / cfg.model.loop.controller_dt_s
    res["hold_python_us_per_tick"] = (whole_s - kernel_s) / n_ticks * 1e6
    replay_s, res["bare_replay_identical"] = bare_replay(cfg, s)
    res["bare_rtf"] = rtf(DUR, replay_s)
    n, best = int(DUR / cfg.model.loop.physics_dt_s), math.inf
    for _ in range(5):                                   # best of five, as the replay
        bare = Twin(cfg, s.make_base(), seed=0)
        t0 = time.perf_counter()
        mujoco.mj_step(bare.m, bare.d, n)
        best = min(best, time.perf_counter() - t0)
    res["bare_static_rtf"] = rtf(DUR, best)
    res["hold_over_bare"] = res["hold_rtf"] / res["bare_rtf"]
    res["hold_over_bare_ceiling"] = res["hold_kernel_only_rtf"] / res["bare_rtf"]
    res["hold_over_bare_ceiling_with_sea"] = res["hold_kernel_and_sea_rtf"] / res["bare_rtf"]
    res["hold_python_kernel_rtf"] = hold_rtf(cfg, s, "python")
    print(f"[1] hold, {DUR:.0f} s boat: {res['hold_rtf']:6.1f}x real time | bare MuJoCo, the same motion replayed by "
          f"mujoco.rollout: {res['bare_rtf']:6.1f}x (final state identical: {res['bare_replay_identical']}) | "
          f"hold/bare = {res['hold_over_bare']:.2f} (target >= 0.75)")
    print(f"    compiled kernel alone (mj_step + the accelerometer's two evaluations + steppers + truth): "
          f"{res['hold_kernel_only_rtf']:.1f}x = {res['hold_over_bare_ceiling']:.2f} of bare (the ceiling with no "
          f"Python at all) | Python per 50 ms tick: {res['hold_python_us_per_tick']:.0f} us")
    print(f"    the kernel and the sea (the wave components sampled at the 200 Hz nodes, {res['sea_ms_per_sim_s']:.2f} ms "
          f"per simulated s; the bare replay is handed its controls): {res['hold_kernel_and_sea_rtf']:.1f}x = "
          f"{res['hold_over_bare_ceiling_with_sea']:.2f} of bare, the ceiling with nothing else")
    print(f"    bare mj_step of the model at rest (solver idle): {res['bare_static_rtf']:.1f}x | reference (Python) "
          f"kernel: {res['hold_python_kernel_rtf']:.1f}x | kernel first call {res['first_call_s']:.2f} s")

    for key, ctrl, target in (("thesis_rtf", "thesis", 60), ("complementary_rtf", "thesis-complementary", 120)):
        res[key] = max(run("boat", ctrl, duration_s=DUR, baseline=False).metrics["realtime_factor"]
                       for _ in range(2))                # best of two
        print(f"[2] {ctrl}, {DUR:.0f} s boat, one core: {res[key]:6.1f}x real time  (target >= {target}x)")
    _, k_s, sea_s, imu_s = closed_loop_split("thesis-complementary")
    res["complementary_kernel_ms_per_sim_s"], res["complementary_sea_ms_per_sim_s"] = 1e3 * k_s / DUR, 1e3 * sea_s / DUR
    res["complementary_imu_ms_per_sim_s"] = 1e3 * imu_s / DUR
    res["complementary_ceiling_rtf"] = rtf(DUR, k_s + sea_s)
    res["complementary_ceiling_with_imu_rtf"] = rtf(DUR, k_s + sea_s + imu_s)
    print(f"    thesis-complementary's kernel {res['complementary_kernel_ms_per_sim_s']:.2f} + sea "
          f"{res['complementary_sea_ms_per_sim_s']:.2f} ms per simulated s: {res['complementary_ceiling_rtf']:.0f}x with "
          "no Python per tick at all; with the MPU-6050 model the controller reads "
          f"({res['complementary_imu_ms_per_sim_s']:.2f} ms): {res['complementary_ceiling_with_imu_rtf']:.0f}x (target 120x)")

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
    floor = b[NESTED] + b["physics kernel (compiled)"]
    res["thesis_ceiling_rtf"] = 1e3 / floor
    res["thesis_ceiling_with_sea_rtf"] = 1e3 / (floor + res["sea_ms_per_sim_s"])
    print(f"    filterpy + the compiled kernel alone: {floor:.2f} ms per simulated second -> the thesis stack cannot "
          f"exceed {res['thesis_ceiling_rtf']:.0f}x while filterpy runs per sample, {res['thesis_ceiling_with_sea_rtf']:.0f}x "
          "with the sea (target 60x)")
    jobs = os.cpu_count() or 1
    res["sweep_1000_floor_s"] = 1000 * 60.0 * (floor / 1e3 + 1.0 / res["hold_kernel_only_rtf"]) / jobs
    res["sweep_1000_floor_with_sea_s"] = res["sweep_1000_floor_s"] + 1000 * 60.0 * 2 * res["sea_ms_per_sim_s"] / 1e3 / jobs
    print(f"    1000 seeds x 60 s on {jobs} cores with nothing but filterpy and the kernels (thesis run + hold baseline): "
          f"{res['sweep_1000_floor_s']:.0f} s, {res['sweep_1000_floor_with_sea_s']:.0f} s with both runs' sea (target < 600 s)")
    Path("runs").mkdir(exist_ok=True)
    Path("runs/bench.json").write_text(json.dumps(res, indent=2) + "\n")
    print("-> runs/bench.json")


if __name__ == "__main__":
    main()
