"""``ptz-twin reproduce``: the thesis' results next to the twin's and the linear model's, with verdicts.

    from twin.thesis.reproduce import reproduce
    report_md = reproduce(Path("runs/reproduce"), quick=False, seed=0)

Writes ``report.md``, ``reproduce.json`` (every number of the report, machine-readable; wall-clock values only
under ``timings``) and the PNG figures into ``out_dir``. Rows: identification (sec. 6.2), the simulated closed
loop on the identified model and on the twin (sec. 8.3), the experiments of ch. 9, the reference generation of
sec. 5.2, and the tilt study (sec. 9.2, 10.3; twin/thesis/tilt_study.py). Same seed -> same numbers; ``quick`` shortens
every run (for tests) but runs the same code.

``progress(stage, done, total, unit)`` (optional) follows the work stage by stage, in this order: ``STAGES[0]``
(the twin runs, in simulated seconds, ``unit`` "sim s"), ``STAGES[1]`` (the tilt study's failure map, when a
variant explains the thesis' tilt result), ``STAGES[2]`` (the step identifications, ``unit`` "step") and
``STAGES[3]`` (the figures and the report); each stage starts with done = 0 and ends with done = total.
"""
from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Callable

from controllers.design.pid_design import PLANT_DELAY_S, PLANT_POLE_RAD_S
from controllers.loops.pid import CONTROL_PERIOD_S
from twin.thesis import tilt_study
from twin.thesis.identify import identify
from controllers.core.overrides import apply_overrides
from twin.thesis.figures import write_all
from twin.thesis.jobs import default_workers, run_jobs
from twin.thesis.linear import axis_settings
from twin.thesis import tilt_fit
from twin.thesis.plan import FULL, IDEAL_TILT, QUICK, joint_experiments, refgen_scenarios, stack_jobs
from twin.thesis.refgen import SHAPES, oracle, time_reference_step_us, twin_cancellation
from twin.thesis.report import write_json, write_markdown
from twin.thesis.rows import Evidence, simulation_rows
from twin.thesis.rows_real import NEGLIGIBLE_OF_H, REFGEN_TIME_S, real_rows
from twin.thesis.tilt_conclusion import conclude
from twin.loop.twin import TwinConfig


#: The stages ``progress`` reports, in order.
STAGES = ("twin runs", "tilt study: failure map", "identification", "figures and report")
Progress = Callable[[str, float, float, str], None]


def _no_progress(stage: str, done: float, total: float, unit: str) -> None:
    pass


def _runs_progress(progress: Progress, stage: str):
    """run_jobs' callback -> ``progress(stage, simulated done, simulated total, "sim s")``."""
    return lambda n, n_total, done_s, total_s: progress(stage, done_s, total_s, "sim s")


def _identification(seed: int, cand: tilt_study.Variant | None,
                    progress: Progress = _no_progress) -> tuple[dict[str, Any], dict[str, Any]]:
    steps = [("pan", "pan", None), ("tilt", "tilt", None),
             (IDEAL_TILT, "tilt", apply_overrides(TwinConfig(), {"model.drive.preset": IDEAL_TILT}))]
    if cand is not None:
        steps.append(("candidate", "tilt", tilt_study.config(cand)))
    raw: dict[str, Any] = {}
    for i, (key, axis, cfg) in enumerate(steps):
        progress(STAGES[2], i, len(steps), "step")
        raw[key] = identify(axis, seed=seed) if cfg is None else identify(axis, cfg, seed=seed)
    progress(STAGES[2], len(steps), len(steps), "step")
    ident: dict[str, Any] = {k: raw[k].to_json() for k in raw}
    if cand is not None:
        ident["candidate"] = {**ident["candidate"], "label": cand.label, "key": cand.key}
    return ident, {k: raw[k] for k in ("pan", "tilt")}


def _study(results: dict[str, Any], D, seed: int, workers: int,
           progress: Progress = _no_progress) -> tuple[dict[str, Any], tilt_study.Variant | None]:
    rows = tilt_study.table(results)
    cand = tilt_study.first_explaining(rows)
    boundary = None
    if cand is not None:
        results.update(run_jobs(tilt_study.map_jobs(cand, D.sine_s, seed), workers,
                                progress=_runs_progress(progress, STAGES[1])))
        boundary = tilt_study.boundary_map(cand, results)
    info = None if cand is None else {"key": cand.key, "label": cand.label,
                                      "amax_rad_s2": tilt_study.config(cand).model.drive.tilt.amax_rad_s2}
    return {"rows": rows, "boundary": boundary, "candidate": info, "notes": tilt_study.NOTES}, cand


def reproduce(out_dir: Path | str, quick: bool = False, seed: int = 0, workers: int | None = None,
              progress: Progress | None = None) -> Path:
    """Run everything, write report.md, reproduce.json and the figures into out_dir; returns report.md's path.
    ``progress``: see the module docstring."""
    say = progress or _no_progress
    t_all = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    D = QUICK if quick else FULL
    n_workers = workers if workers is not None else default_workers()
    exps = {e.key: e for e in joint_experiments(D)}
    jobs = ([e.twin_job(seed) for e in exps.values()] + stack_jobs(D, seed) + tilt_study.jobs(D.sine_s, seed)
            + tilt_fit.jobs(D.sine_s, D.step_s, seed))
    t0 = time.perf_counter()
    results = run_jobs(jobs, n_workers, progress=_runs_progress(say, STAGES[0]))
    study, cand = _study(results, D, seed, n_workers, say)
    runs_wall = time.perf_counter() - t0
    ident, ident_raw = _identification(seed, cand, say)
    study["conclusion"] = conclude(study["rows"], study["boundary"], ident)
    linear = {k: e.linear() for k, e in exps.items()}
    scen = refgen_scenarios(D)
    desired = {s: scen[s].desired_euler_rad[1] for s in SHAPES}
    refgen_us = time_reference_step_us(D.refgen_timing_calls)
    refgen = {"oracle": {s: oracle(s) for s in SHAPES}, "desired_pitch_rad": desired,
              "twin": {s: twin_cancellation(results[f"refgen/{s}"], s, desired[s]) for s in SHAPES},
              "twin_ideal_tilt": twin_cancellation(results[f"refgen/triangle@{IDEAL_TILT}"], "triangle",
                                                   desired["triangle"]),
              "timing_calls": D.refgen_timing_calls,
              "time_ok": refgen_us * 1e-6 <= min(REFGEN_TIME_S, NEGLIGIBLE_OF_H * CONTROL_PERIOD_S)}
    fit = tilt_fit.table(results)
    ev = Evidence(results, linear, exps, ident, refgen, study, D, fit)
    rows = simulation_rows(ev) + real_rows(ev)
    say(STAGES[3], 0, 1, "step")
    figures = [p.name for p in write_all(out, ev, ident_raw)]
    walls = [r["wall_s"] for r in results.values()]
    simulated = sum(j.duration_s for j in jobs) + sum(r["metrics"]["duration_s"] for k, r in results.items()
                                                      if k.startswith("map/") and r["metrics"])
    timings = {"total_wall_s": time.perf_counter() - t_all, "runs_wall_s": runs_wall, "workers": n_workers,
               "n_runs": len(results), "simulated_s": simulated, "refgen_step_us": refgen_us,
               "mean_realtime_factor": sum(r["metrics"]["duration_s"] / r["wall_s"] for r in results.values()
                                           if r["metrics"]) / max(1, sum(1 for r in results.values() if r["metrics"])),
               "per_run_wall_s": dict(zip(results, walls))}
    doc = {"meta": {"seed": seed, "quick": quick, "durations": dataclasses.asdict(D), "h_s": CONTROL_PERIOD_S,
                    "plant": {"a_rad_s": PLANT_POLE_RAD_S, "delay_s": PLANT_DELAY_S},
                    "gains": {a: dataclasses.asdict(axis_settings(a).gains) for a in ("pan", "tilt")}},
           "rows": rows, "identification": ident, "tilt_study": study, "tilt_fit": fit,
           "refgen": {"oracle": {s: {k: v for k, v in o.items() if not hasattr(v, "shape")}
                                 for s, o in refgen["oracle"].items()},
                      "twin": refgen["twin"], "twin_ideal_tilt": refgen["twin_ideal_tilt"],
                      "desired_pitch_rad": desired},
           "runs": {k: {"metrics": r["metrics"], "error": r["error"]} for k, r in sorted(results.items())},
           "figures": figures, "timings": timings}
    write_json(out / "reproduce.json", doc)
    report = write_markdown(out / "report.md", doc)
    say(STAGES[3], 1, 1, "step")
    return report
