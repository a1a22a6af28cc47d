"""``ptz-twin faults``: every fault of the catalogue alone on one scenario, against one fault-free run.

Per fault (all runs share scenario, controller and seed; the fault starts at ``start_s``, default 2 s after the
scenario's still start and fade-in; a run ends ``RECOVERY_WINDOW_S + HOLD_S`` after its fault):

* ``peak_los_error_deg``: the largest LOS error from the fault's start until ``RECOVERY_WINDOW_S`` after its end;
* ``recovery_s``: the time from the fault's end until the LOS error is back within ``2 x`` the fault-free run's
  LOS error for good (to the end of the run, which lasts ``HOLD_S`` beyond the recovery window); the fault-free
  figure is the RMS of its LOS error over the same span of time (from the fault's start to the faulted run's end), so a
  recovery means the error is of the size it would have been without the fault. None: never recovered. A fault
  that moves the operating point for good (``Fault.settled_reference``: ``base_fast_turn`` leaves the boat on a
  heading 160 deg away, where the camera sees the sea's motion from another side) is judged against a run on the
  new operating point instead (the same turn made before the run starts, the camera built on its target); the
  row's ``reference`` says which;
* ``lost_steps``: pan + tilt lost steps beyond the fault-free run's;
* ``detected``: one of the kind's ``DETECTED_BY`` diagnostics (controllers/core/health.py) was set from the
  fault's start until the recovery window's end, and not in the fault-free run over the same window (those are
  listed as ``false_alarm_signals`` and do not count);
* ``finite``: no value of the ticks, the truth or the controller's diagnostics is non-finite where the fault-free
  run's is finite (NaN never flows out; a controller's NaN-by-design markers, e.g. no reference while calibrating,
  are the fault-free run's too);
* ``max_cmd_dps``: the largest velocity command (an unbounded slew shows here).

faults.json and faults.txt (the table) are written atomically (a temporary name, renamed at the end).
"""
from __future__ import annotations

import json
import math
import os
import secrets
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from controllers.core.validation import ParameterError
from twin.faults.catalogue import fault_class, fault_kinds, fault_to_table, make_fault

RECOVERY_WINDOW_S = 2.0     # the target: recovered within 2 s after the fault ends
HOLD_S = 2.0                # the run goes on this long beyond the recovery window (a recovery must hold)
MIN_HOLD_S = 0.5            # a later recovery counts only if it holds this long before the run ends (10 ticks)
ERROR_FACTOR = 2.0          # "within 2x the fault-free LOS error"
DEFAULT_DELAY_S = 2.0       # the fault starts this long after the scenario's settle time


def _clock0(result) -> float:
    """The twin time where the scenario's clock starts: after a power-on still phase (twin/run.py, the predictive
    stack's self-calibration) the faults' start_s is on the scenario's clock."""
    return float((result.meta or {}).get("power_on_still_s") or 0.0)


def _los_deg(result) -> tuple[np.ndarray, np.ndarray]:
    from twin.evaluation.metrics import los_error_rad
    f = result.fine
    t = np.asarray(f["t_s"], dtype=float) - _clock0(result)
    e = np.degrees(los_error_rad(np.asarray(f["cam_quat_ned_wxyz"]), np.asarray(f["desired_quat_ned_wxyz"])))
    return t, e


def _nonfinite(result) -> dict[str, np.ndarray]:
    out = {}
    for group, table in (("ticks", result.ticks), ("diag", result.diagnostics), ("fine", result.fine)):
        for k, v in table.items():
            a = np.asarray(v, dtype=float)
            out[f"{group}.{k}"] = ~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1)
    return out


def _new_nonfinite(result, reference) -> list[str]:
    ref = _nonfinite(reference)
    bad = []
    for k, m in _nonfinite(result).items():       # the faulted run is no longer than the reference: its prefix
        r = ref.get(k)
        if r is None or r.shape[0] < m.shape[0]:
            if m.any():
                bad.append(k)
        elif (m & ~r[:m.shape[0]]).any():
            bad.append(k)
    return bad


def evaluate(result, reference, fault) -> dict[str, Any]:
    """One row of faults.json for the faulted ``result`` against the fault-free ``reference``."""
    t, e = _los_deg(result)
    tr, er = _los_deg(reference)
    ok, okr = np.isfinite(e) & np.isfinite(t), np.isfinite(er) & np.isfinite(tr)
    t_end = fault.end_s
    span = okr & (tr >= fault.start_s) & (tr <= float(np.nanmax(t)) + 1e-9)   # the faulted run's span
    ref_rms = float(np.sqrt(np.mean(er[span] ** 2))) if span.any() else math.nan
    thr = ERROR_FACTOR * ref_rms
    during = ok & (t >= fault.start_s) & (t <= t_end + RECOVERY_WINDOW_S)
    peak = float(e[during].max()) if during.any() else math.nan
    after = ok & (t >= t_end)
    above = np.flatnonzero(after & (e > thr))
    t_last = float(t[ok][-1]) if ok.any() else math.nan
    if not after.any():
        recovery = None
    elif above.size == 0:
        recovery = 0.0
    else:
        i = int(above[-1])
        nxt = np.flatnonzero(ok[i + 1:])
        recovery = None if nxt.size == 0 or t[i] >= t_last - 1e-9 else float(t[i + 1 + nxt[0]] - t_end)
        if recovery is not None and t_last - (t_end + recovery) < MIN_HOLD_S - 1e-9:
            recovery = None                    # back only in the run's last moments: not known to hold
    lost = lambda r: sum(float((r.metrics.get(a) or {}).get("lost_steps") or 0.0) for a in ("pan", "tilt"))  # noqa
    tt = np.asarray(result.ticks["t_s"], dtype=float) - _clock0(result)
    win = (tt >= fault.start_s) & (tt <= t_end + RECOVERY_WINDOW_S)
    flags = [k for k in type(fault).DETECTED_BY if k in result.diagnostics]
    ttr = np.asarray(reference.ticks["t_s"], dtype=float) - _clock0(reference)
    win_r = (ttr >= fault.start_s) & (ttr <= t_end + RECOVERY_WINDOW_S)

    def raised(r, k, w):
        return bool(np.nan_to_num(np.asarray(r.diagnostics[k], dtype=float)[w]).max(initial=0.0) > 0.5)
    false_alarms = [k for k in flags if k in reference.diagnostics and raised(reference, k, win_r)]
    detected = any(raised(result, k, win) for k in flags if k not in false_alarms)
    scen = tt >= -1e-9                         # the scenario's time: not a power-on calibration's own sweep
    cmd = np.abs(np.concatenate([np.asarray(result.ticks[f"{a}_cmd_rad_s"], dtype=float)[scen]
                                 for a in ("pan", "tilt")]))
    bad = _new_nonfinite(result, reference)
    return {"kind": fault.kind, "start_s": fault.start_s, "end_s": t_end,
            "peak_los_error_deg": peak if math.isfinite(peak) else None,
            "recovery_s": recovery, "lost_steps": lost(result) - lost(reference), "detected": detected,
            "finite": not bad, "nonfinite_signals": bad, "false_alarm_signals": false_alarms,
            "max_cmd_dps": float(np.degrees(np.nanmax(cmd))) if cmd.size else None,
            "reference_los_rms_deg": ref_rms if math.isfinite(ref_rms) else None,
            "threshold_deg": thr if math.isfinite(thr) else None, "fault": fault_to_table(fault)}


def crashed(fault, error: BaseException) -> dict[str, Any]:
    """The row of a run that stopped (a non-finite command, an unstable simulation, a controller's exception)."""
    return {"kind": fault.kind, "start_s": fault.start_s, "end_s": fault.end_s, "peak_los_error_deg": None,
            "recovery_s": None, "lost_steps": None, "detected": False, "finite": False, "nonfinite_signals": [],
            "max_cmd_dps": None, "reference_los_rms_deg": None, "threshold_deg": None, "fault": fault_to_table(fault),
            "error": f"{type(error).__name__}: {' '.join(str(error).split())}"}


def _run_faulted(args) -> Any:
    """One faulted run (a worker of :func:`run_campaign`): the RunResult, or the error row if it stopped."""
    s, controller, fault, kw = args
    from twin.run import run
    try:
        return run(s, controller, faults=[fault], **kw)
    except (ArithmeticError, ValueError, RuntimeError) as e:   # the run stopped: the controller did not survive
        return crashed(fault, e)


def run_campaign(scenario: str = "boat", controller: str = "predictive", *, seed: int = 0,
                 kinds: Sequence[str] | None = None, start_s: float | None = None,
                 progress: Callable[[str], None] | None = None, overrides: dict | None = None,
                 jobs: int = 1) -> list[dict]:
    """Each kind (default: the whole catalogue) alone with its default parameters, starting at ``start_s``.

    Each faulted run lasts start + its fault + RECOVERY_WINDOW_S + HOLD_S; the fault-free run as long as the
    longest, and is compared over each faulted run's span. ``jobs`` > 1 runs the faulted runs in processes."""
    from scenarios.loader import load
    from twin.run import run
    s = load(scenario)
    dropped = len(s.faults)
    s = replace(s, faults=())                      # the catalogue alone, not the scenario's own faults
    kinds = tuple(kinds) if kinds else fault_kinds()
    for k in kinds:
        fault_class(k)                             # unknown kinds fail before any simulation
    t0 = s.settle_s + DEFAULT_DELAY_S if start_s is None else float(start_s)
    if not (math.isfinite(t0) and t0 >= 0):
        raise ParameterError(f"start_s = {start_s!r} is not allowed; expected a time >= 0 s")
    if any(k in ("faults", "faults+") for k in (overrides or {})):
        raise ParameterError("overrides: faults are not allowed; the campaign injects each kind alone (kinds=...)")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ParameterError(f"jobs = {jobs!r} is not allowed; expected an integer >= 1")
    faults = [make_fault(k, start_s=t0) for k in kinds]
    length = lambda f: f.end_s + RECOVERY_WINDOW_S + HOLD_S  # noqa: E731
    kw = dict(seed=seed, overrides=overrides or {}, baseline=False)
    if progress:
        progress("fault-free")
    reference = run(s, controller, duration_s=max(length(f) for f in faults), **kw)
    settled = {}                                   # a fault that moves the operating point: its own reference
    for f in faults:
        if (ref_s := f.settled_reference(s)) is not None:
            if progress:
                progress(f"{f.kind} (settled reference)")
            settled[f.kind] = run(ref_s, controller, duration_s=length(f), **kw)
    work = [(s, controller, f, {**kw, "duration_s": length(f)}) for f in faults]
    if jobs == 1:
        results = []
        for w in work:
            if progress:
                progress(w[2].kind)
            results.append(_run_faulted(w))
    else:
        from concurrent.futures import ProcessPoolExecutor
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            results = list(ex.map(_run_faulted, work))
    rows = []
    for f, r in zip(faults, results):
        row = r if isinstance(r, dict) else evaluate(r, settled.get(f.kind, reference), f)
        row["reference"] = "settled_fault" if f.kind in settled else "fault-free"
        if dropped:
            row["scenario_faults_left_out"] = dropped
        row.update(controller=reference.controller, scenario=s.name, seed=seed, duration_s=length(f))
        rows.append(row)
    return rows


def table(rows: Sequence[dict]) -> str:
    """The campaign as a fixed-width text table."""
    def f(x, nd=2):
        return "never" if x is None else f"{x:.{nd}f}"
    head = ("fault", "peak LOS [deg]", "recovery [s]", "lost steps", "detected", "finite", "max cmd [deg/s]")
    lines, notes = [head], []
    for r in rows:
        if r.get("error"):
            lines.append((r["kind"], "-", "never", "-", "no", "NO", "-"))
            notes.append(f"  {r['kind']}: the run stopped: {r['error'][:160]}")
            continue
        lines.append((r["kind"], f(r["peak_los_error_deg"]), f(r["recovery_s"]), f"{r['lost_steps']:.0f}",
                      "yes" if r["detected"] else "no", "yes" if r["finite"] else "NO",
                      f(r["max_cmd_dps"], 0)))
        if r.get("reference") == "settled_fault":
            notes.append(f"  {r['kind']}: recovery against the run on the new operating point (the turn made before "
                         f"the run: the boat on its new heading), RMS ~{f(r['reference_los_rms_deg'], 3)} deg")
    w = [max(len(str(x[i])) for x in lines) for i in range(len(head))]
    out = ["  ".join(str(x[i]).ljust(w[i]) if i == 0 else str(x[i]).rjust(w[i]) for i in range(len(head)))
           for x in lines]
    if rows and rows[0].get("scenario_faults_left_out"):
        notes.append(f"  the scenario's own [[faults]] ({rows[0]['scenario_faults_left_out']}) were left out: each kind "
                     "runs alone")
    out += notes
    ok = [r for r in rows if not r.get("error")]
    ok = [r for r in ok if r.get("reference") != "settled_fault"] or ok
    if ok:
        r0 = ok[0]
        out.insert(0, f"{r0['controller']} on {r0['scenario']} (seed {r0['seed']}, faults at {r0['start_s']:.1f} s, "
                      f"runs to {RECOVERY_WINDOW_S + HOLD_S:g} s after each; recovery: LOS error back within "
                      f"{ERROR_FACTOR:g} x the fault-free RMS, ~{f(r0['reference_los_rms_deg'], 3)} deg)")
    return "\n".join(out) + "\n"


def atomic_write_text(path: Path, text: str) -> None:
    """Write to a temporary name beside ``path`` and rename it into place (no half-written file, ever)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "x") as fh:               # the umask's permissions, like any file the CLI writes
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write(rows: Sequence[dict], out_dir: Path) -> dict[str, Path]:
    out = Path(out_dir)
    paths = {"json": out / "faults.json", "table": out / "faults.txt"}
    atomic_write_text(paths["json"], json.dumps(list(rows), indent=2, allow_nan=False) + "\n")
    atomic_write_text(paths["table"], table(rows))
    return paths
