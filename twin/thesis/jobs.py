"""Independent twin runs for the reproduction report, executed in a process pool, keyed and deterministic.

A :class:`Job` is one ``twin.run.run`` call. Workers return only what the report needs (metrics without the
wall-clock fields, a few tick columns), so results pickle cheaply; timing goes to a separate table. Each run
depends only on its own job (scenario, seed, overrides), so the result does not depend on the worker count
or the completion order.
"""
from __future__ import annotations

import math
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from scenarios.experiments import Experiment
from scenarios.loader import Scenario, load

#: Tick columns kept from each run (SI; see twin/loop/recorder.py).
TICK_COLUMNS = ("t_s", "pan_ref_rad", "tilt_ref_rad", "pan_encoder_rad", "tilt_encoder_rad", "pan_rad", "tilt_rad",
                "pan_lost_steps", "tilt_lost_steps", "base_euler_rad", "cam_euler_rad", "est_euler_rad")
_TIMING_KEYS = ("wall_s", "realtime_factor")


@dataclass(frozen=True)
class Job:
    key: str
    scenario: Scenario | str
    duration_s: float
    controller: str | None = None
    seed: int = 0
    overrides: dict[str, Any] = field(default_factory=dict)
    baseline: bool = False


def with_experiment(name: str, exp: Experiment, duration_s: float | None = None) -> Scenario:
    """Scenario ``name`` with another experiment; the start angles follow the experiment (scenarios/loader.py)."""
    s = load(name)
    pan0, tilt0 = exp.initial_angles_rad()
    return replace(s, experiment=exp, initial_pan_rad=pan0, initial_tilt_rad=tilt0,
                   duration_s=duration_s if duration_s is not None else s.duration_s)


def experiment_of(name: str) -> Experiment:
    exp = load(name).experiment
    if exp is None:
        raise ValueError(f"scenario {name!r} has no [experiment] table")
    return exp


def run_job(job: Job) -> dict[str, Any]:
    """One run -> {"metrics", "ticks", "error", "wall_s"}; an unstable simulation is a result, not a crash."""
    from twin.run import run
    from twin.loop.twin import SimulationUnstableError
    t0 = time.perf_counter()
    try:
        r = run(job.scenario, job.controller, duration_s=job.duration_s, seed=job.seed,
                overrides=dict(job.overrides), baseline=job.baseline)
    except SimulationUnstableError as e:
        return {"metrics": None, "ticks": None, "error": str(e), "wall_s": time.perf_counter() - t0}
    metrics = {k: v for k, v in r.metrics.items() if k not in _TIMING_KEYS}
    ticks = {k: np.asarray(r.ticks[k], dtype=float).copy() for k in TICK_COLUMNS if k in r.ticks}
    return {"metrics": metrics, "ticks": ticks, "error": None, "wall_s": time.perf_counter() - t0}


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


#: ``progress(runs_done, runs_total, simulated_done_s, simulated_total_s)``: called by :func:`run_jobs` in the
#: calling process once before the first job finishes (0 done) and after each job (completion order).
JobProgress = Callable[[int, int, float, float], None]


def run_jobs(jobs: list[Job], workers: int | None = None,
             progress: JobProgress | None = None) -> dict[str, dict[str, Any]]:
    """All jobs, keyed by ``Job.key`` (duplicates are an error). Longest first for load balance.

    ``progress`` (:data:`JobProgress`) counts the finished jobs and their simulated seconds (``Job.duration_s``,
    the measure of the work: a run's wall time is about proportional to it), so that a caller can show an ETA.
    The results do not depend on it or on the completion order."""
    keys = [j.key for j in jobs]
    if len(set(keys)) != len(keys):
        dup = sorted({k for k in keys if keys.count(k) > 1})
        raise ValueError(f"duplicate job keys: {', '.join(dup)}")
    order = sorted(jobs, key=lambda j: -j.duration_s)
    total_s = float(sum(j.duration_s for j in order))
    done = {"n": 0, "s": 0.0}

    def finished(job: Job) -> None:
        done["n"] += 1
        done["s"] += job.duration_s
        if progress is not None:
            progress(done["n"], len(order), done["s"], total_s)
    if progress is not None:
        progress(0, len(order), 0.0, total_s)
    n = workers if workers is not None else default_workers()
    by_key: dict[str, dict[str, Any]] = {}
    if n <= 1 or len(order) <= 1:
        for j in order:
            by_key[j.key] = run_job(j)
            finished(j)
    else:
        with ProcessPoolExecutor(max_workers=n) as ex:
            futures = {ex.submit(run_job, j): j for j in order}      # submitted longest first
            for fut in as_completed(futures):
                j = futures[fut]
                by_key[j.key] = fut.result()
                finished(j)
    return {j.key: by_key[j.key] for j in order}


# ----------------------------------------------------------------------------------------------- tick analysis
def encoder_near(ref_rad: np.ndarray, encoder_rad: np.ndarray) -> np.ndarray:
    """The encoder angle taken modulo 2 pi next to the reference: pan's encoder wraps to [-pi, pi) (eq. 3.1)."""
    d = np.asarray(encoder_rad, dtype=float) - np.asarray(ref_rad, dtype=float)
    return ref_rad + (d + math.pi) % (2 * math.pi) - math.pi


def window(ticks: dict[str, np.ndarray], t_from_s: float, t_to_s: float = math.inf) -> np.ndarray:
    t = ticks["t_s"]
    return (t >= t_from_s - 1e-9) & (t <= t_to_s + 1e-9)


def sine_distortion(t_s: np.ndarray, ref: np.ndarray, y: np.ndarray, freq_hz: float) -> float | None:
    """RMS of y minus its best-fit sinusoid (+ offset) at freq_hz, relative to the reference's RMS about its mean.

    0 for a clean sinusoidal response; a slipping stepper, a saturating ramp generator or a limit cycle show up
    as harmonics and raise it (thesis Fig. 9.5's "does not follow").
    """
    ok = np.isfinite(t_s) & np.isfinite(ref) & np.isfinite(y)
    t, r, yy = t_s[ok], ref[ok], y[ok]
    if t.size < 5:
        return None
    wt = 2 * math.pi * freq_hz * t
    X = np.column_stack((np.sin(wt), np.cos(wt), np.ones_like(wt)))
    coef = np.linalg.lstsq(X, yy, rcond=None)[0]
    r_rms = float(np.std(r))
    if r_rms <= 0:
        return None
    return float(np.sqrt(np.mean((yy - X @ coef) ** 2)) / r_rms)


def best_lag_s(t_s: np.ndarray, ref: np.ndarray, y: np.ndarray, max_lag_s: float = 1.0,
               resolution_s: float = 0.005) -> float | None:
    """The delay tau in [0, max_lag_s] minimizing rms(y(t) - ref(t - tau)) (ref interpolated linearly)."""
    ok = np.isfinite(ref) & np.isfinite(y)
    t, r, yy = t_s[ok], ref[ok], y[ok]
    if t.size < 10:
        return None
    lags = np.arange(0.0, max_lag_s + resolution_s / 2, resolution_s)
    sel = t >= t[0] + max_lag_s
    costs = [float(np.mean((yy[sel] - np.interp(t[sel] - tau, t, r)) ** 2)) for tau in lags]
    return float(lags[int(np.argmin(costs))])


def stop_overshoots_rad(t_s: np.ndarray, ref: np.ndarray, y: np.ndarray, moving_rad_s: float,
                        still_rad_s: float, look_s: float = 1.5) -> list[dict[str, float]]:
    """Where a ramp reference suddenly becomes constant (Figs 9.13-9.14): the overshoot of y past the final value.

    A stop is a tick where the mean |reference rate| over the previous 0.5 s was >= moving_rad_s and the rate stays
    <= still_rad_s over the next 0.5 s (the first such tick of a stop). Overshoot = max over the next look_s of
    (y - ref) in the direction of the preceding motion.
    """
    dt = float(np.median(np.diff(t_s)))
    n = max(1, int(round(0.5 / dt)))
    rate = np.gradient(ref, t_s)
    out, last = [], -math.inf
    for i in range(n, len(t_s) - n):
        before, after = rate[i - n:i], rate[i:i + n]
        if t_s[i] - last < 2 * look_s or np.mean(np.abs(before)) < moving_rad_s or np.max(np.abs(after)) > still_rad_s:
            continue
        direction = math.copysign(1.0, float(np.mean(before)))
        sel = (t_s >= t_s[i]) & (t_s <= t_s[i] + look_s)
        over = float(np.max(direction * (y[sel] - ref[sel])))
        out.append({"t_s": float(t_s[i]), "overshoot_rad": max(0.0, over), "rate_before_rad_s": float(np.mean(before))})
        last = t_s[i]
    return out
