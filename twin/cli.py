"""``ptz-twin``: list, show, run and batch scenarios, sweep and tune, inject faults, identify the drives, reproduce the thesis.

Errors the user can fix (unknown scenario, bad --set, unreadable file, a flag's value out of range, an output
folder that is a file or not writable, a simulation that went unstable) print one line ``ptz-twin: error: ...`` on
stderr and exit with status 2; the flags are checked before any simulation runs. A closed stdout
(``ptz-twin list | head``) ends quietly with status 141 (128 + SIGPIPE, what a shell reports for ``ls | head``).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

EXIT_USAGE = 2
EXIT_BROKEN_PIPE = 141   # 128 + SIGPIPE (13): the status a shell shows for a writer killed by a closed pipe


class UserError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``ptz-twin: error: <message> (see `ptz-twin run --help`)``, exit 2."""

    def error(self, message: str):  # type: ignore[override]
        print(f"ptz-twin: error: {message} (see `{self.prog} --help`)", file=sys.stderr)
        sys.exit(EXIT_USAGE)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("ptz-twin")
    except PackageNotFoundError:
        return "(version unknown: the package is not installed)"


def _check_out_dir(flag: str, path: Path) -> None:
    """The output folder can be created or written: not a file, its nearest existing ancestor a writable folder.
    Nothing is created here (the check runs before the simulation; the folder is made when the results are written)."""
    if path.exists() and not path.is_dir():
        raise UserError(f"{flag} {str(path)!r} is an existing file; expected a folder (existing or new)")
    probe = path
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise UserError(f"{flag} {str(path)!r}: {str(probe)!r} is a file, so the folder cannot be created; "
                        "expected a path under a folder")
    import tempfile
    try:        # a real probe (os.access says yes to root on a read-only file system); an unnamed file, gone on close
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as e:
        raise UserError(f"{flag} {str(path)!r}: cannot write in the folder {str(probe)!r} ({e.strerror}); "
                        "expected a folder you can write to") from None


def _check_rrd_file(path: Path) -> None:
    if path.is_dir():
        raise UserError(f"--rrd {str(path)!r} is a folder; expected a file name (e.g. run.rrd)")
    _check_out_dir("--rrd", path.parent)


def _no_display() -> bool:
    """Linux/BSD without X11 or Wayland: the rerun viewer cannot open a window (macOS and Windows always can)."""
    return (sys.platform.startswith(("linux", "freebsd", "openbsd"))
            and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"))


def _flat_metrics(m: dict[str, Any]) -> dict[str, float]:
    """Dotted numeric leaves of a metrics dict ("los_error_deg.rms": 0.7, ...)."""
    from controllers.core.overrides import flatten
    return {k: float(v) for k, v in flatten(m).items() if isinstance(v, (int, float)) and not isinstance(v, bool)}


_STEP_METRICS = (("amplitude_ratio", "amplitude ratio", ""), ("phase_lag_deg", "phase lag", " deg"),
                 ("overshoot_pct", "overshoot", " %"), ("rise_time_s", "rise time 10-90 %", " s"),
                 ("settling_time_s", "settling time 2 %", " s"))


def _and(items) -> str:
    items = list(items)
    return ", ".join(items[:-1]) + " and " + items[-1] if len(items) > 1 else "".join(items)


def _calibration_s(m: dict[str, Any]) -> tuple[float, float] | None:
    """(end of the controller's power-on calibration on the run's clock [s], the still base before the scenario
    [s]) from ``metrics["calibration"]`` (twin/run.py: the controller's calibration_report() and ``still_s``), or
    None when the run had no calibration phase."""
    cal = m.get("calibration")
    if not isinstance(cal, dict):
        return None
    def seconds(key):
        v = cal.get(key)
        return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else 0.0
    end_s = seconds("sweep_end_s") or seconds("duration_s")
    still_s = seconds("still_s")
    return (end_s, still_s) if max(end_s, still_s) > 0.0 else None


def _summary(m: dict[str, Any], end_to_end_s: float | None = None,
             included: tuple[str, ...] = ("hold baseline", "plots", "recording")) -> str:
    """The run's summary table. ``end_to_end_s``: the wall time of the whole command, which besides the stabilized
    run's simulation spent time on ``included`` (what this run really did: cmd_run passes it)."""
    def f(x, unit="", nd=3):
        return "-" if x is None else f"{x:.{nd}f}{unit}"
    los, roll = m.get("los_error_deg") or {}, m.get("roll_error_deg") or {}
    jit = m.get("los_jitter_deg") or {}
    img = m.get("image_motion_px") or {}
    rtf = f(m["realtime_factor"], "x", 1) + " (the stabilized run's simulation alone"
    cal = _calibration_s(m)
    simulated_s = m["duration_s"] + (cal[1] if cal is not None else 0.0)   # the still phase is simulated too
    if end_to_end_s:
        rtf += f"; {simulated_s / end_to_end_s:.1f}x end to end" + (f": {_and(included)} included)" if included
                                                                     else ")")
    else:
        rtf += ")"
    rows = [("scenario", m["scenario"]), ("controller", m["controller"]),
            ("seed", str(m["seed"]) + (f" (the base's random sources: [base] seed = {m['base_seed']})"
                                       if m.get("base_seed") not in (None, m["seed"]) else "")),
            ("duration", f"{m['duration_s']:g} s"), ("real-time factor", rtf)]
    if cal is not None and cal[1] > 0.0:       # the still phase ran before the scenario, on the run's clock
        rows[3] = ("duration", f"{m['duration_s']:g} s (after {cal[1]:g} s of still base for the power-on "
                               f"calibration: the run's clock ends at {m['duration_s'] + cal[1]:g} s)")
    if not los:
        why = next((w for w in m.get("warnings") or () if w.startswith("no statistics")), "no statistics")
        rows.append(("statistics", why))
        rows.append(("LOS error rms / p95 / max", "none (no statistics window, above)"))
        w = max(len(r[0]) for r in rows)
        return "\n".join(f"  {k:<{w}}  {v}" for k, v in rows)
    rows.append(("statistics window", f"t >= {m['transient_s']:g} s ({_excluded_text(m, cal)})"))
    rows += [("LOS error rms / p95 / max", f"{f(los.get('rms'))} / {f(los.get('p95'))} / {f(los.get('max'))} deg"),
             ("LOS jitter rms / p95", f"{f(jit.get('rms'))} / {f(jit.get('p95'))} deg (the error minus its mean)"),
             ("roll error rms / max", f"{f(roll.get('rms'))} / {f(roll.get('max'))} deg")]
    if m.get("attenuation_db") is not None or m.get("los_error_hold_deg"):
        rows.append(("attenuation vs hold", f"{f(m.get('attenuation_db'), ' dB', 1)} LOS error, "
                     f"{f(m.get('attenuation_jitter_db'), ' dB', 1)} jitter (camera held from the desired axis)"))
    for zoom in ("wide", "tele"):
        z = img.get(zoom) or {}
        rows.append((f"image motion {zoom} rms / p95", f"{f(z.get('rms'), '', 1)} / {f(z.get('p95'), '', 1)} px/frame"))
    for axis in ("pan", "tilt"):
        a = m.get(axis) or {}
        te = a.get("tracking_error_deg") or {}
        extra = [f"{label} {f(a[k], unit, 3 if unit == ' s' else 2)}" for k, label, unit in _STEP_METRICS if k in a]
        rows.append((f"{axis} tracking rms / max", f"{f(te.get('rms'))} / {f(te.get('max'))} deg, lost steps "
                     f"{int(a.get('lost_steps') or 0)}" + (", " + ", ".join(extra) if extra else "")))
    if m.get("image_motion_eis_px") is not None:         # the EIS beside the mechanics (twin/evaluation/eis_metrics.py)
        for zoom in ("wide", "tele"):
            z = (m["image_motion_eis_px"] or {}).get(zoom) or {}
            mu = (m.get("eis_margin_used") or {}).get(zoom) or {}
            rows.append((f"image motion {zoom} mech / +EIS rms", f"{f(z.get('mechanical_rms'), '', 2)} / "
                         f"{f(z.get('rms'), '', 2)} px/frame, margin used p95 {f(mu.get('p95'), '', 2)}, saturated "
                         f"{mu.get('saturated_frames', '-')}/{mu.get('frames', '-')} frames"))
        hr, bl = m.get("horizon_roll_eis_deg") or {}, m.get("blur_tele_px") or {}
        rows.append(("horizon roll mech / +EIS rms", f"{f(roll.get('rms'))} / {f(hr.get('rms'))} deg"))
        rows.append(("blur tele rms / p95", f"{f(bl.get('rms'), '', 2)} / {f(bl.get('p95'), '', 2)} px per exposure "
                     "(no crop removes it)"))
    est = m.get("estimation_error_deg")
    if est:
        rows.append(("estimation error roll/pitch/yaw", f"{f(est.get('roll'))} / {f(est.get('pitch'))} / {f(est.get('yaw'))} deg"))
    w = max(len(r[0]) for r in rows)
    return "\n".join(f"  {k:<{w}}  {v}" for k, v in rows)


def _excluded_text(m: dict[str, Any], cal: tuple[float, float] | None) -> str:
    """What the samples before the statistics window are: the power-on calibration, then start-up."""
    if cal is None or cal[0] <= 0.0:
        return "start-up excluded"
    end_s, still_s = cal
    who = f"{m['controller']}'s " if m.get("controller") else ""
    where = ("on a still base" if still_s >= end_s else
             f"the base still for the first {still_s:g} s" if still_s > 0.0 else "on the moving base")
    rest = m["transient_s"] - end_s
    return (f"0-{end_s:g} s: {who}power-on calibration sweep, {where}, not stabilizing"
            + (f"; then {rest:g} s of start-up excluded" if rest > 0.0 else ""))


def _parse_seeds(text: str) -> list[int]:
    form = "expected A-B with 0 <= A <= B (e.g. 0-19) or a comma list of integers >= 0 (1,5,7)"
    try:
        if "-" in text:
            a, b = (int(x) for x in text.split("-", 1))
            if a > b:
                raise UserError(f"--seeds {text}: the range is empty ({a} > {b}); {form}")
            seeds = list(range(a, b + 1))
        else:
            seeds = [int(x) for x in text.split(",")]
    except ValueError:
        raise UserError(f"--seeds {text}: {form}") from None
    if min(seeds) < 0:
        raise UserError(f"--seeds {text}: seed {min(seeds)} is negative; {form}")
    if len(set(seeds)) != len(seeds):
        raise UserError(f"--seeds {text}: a seed is repeated; expected each seed once")
    return seeds


def _check_run_flags(a: argparse.Namespace) -> list[int] | None:
    """Every --flag of ``run`` whose allowed values are known up front; the seeds of a batch (None: one run)."""
    if a.seed is not None and a.seed < 0:
        raise UserError(f"--seed {a.seed}: expected an integer >= 0")
    if a.seed is not None and a.seeds:
        raise UserError("--seed and --seeds together: give one seed (--seed 3) or a batch (--seeds 0-19)")
    if a.duration is not None and not (math.isfinite(a.duration) and a.duration > 0):
        raise UserError(f"--duration {a.duration:g}: expected a finite number of seconds > 0")
    if a.jobs is not None and a.jobs < 1:
        raise UserError(f"--jobs {a.jobs}: expected a number of processes >= 1")
    if a.jobs is not None and not a.seeds:
        raise UserError(f"--jobs {a.jobs} without --seeds: --jobs runs the seeds of a batch in parallel")
    if a.camera_fps is not None and not (math.isfinite(a.camera_fps) and 0 < a.camera_fps <= 60):
        raise UserError(f"--camera-fps {a.camera_fps:g}: expected a frame rate in (0, 60] frames/s")
    if a.video and a.camera_fps is not None and a.camera_fps != 30:
        raise UserError(f"--video with --camera-fps {a.camera_fps:g}: the video renders at 30 fps; drop --camera-fps")
    if a.video and a.seeds:
        raise UserError("--video with --seeds: a video shows one run; give one --seed")
    if a.seeds:        # a batch keeps metrics only (aggregate.json, runs.csv): these would be ignored
        for flag, given in (("--rrd", a.rrd), ("--spawn", a.spawn), ("--camera-fps", a.camera_fps is not None)):
            if given:
                raise UserError(f"{flag} with --seeds: a batch writes only aggregate.json and runs.csv, no "
                                f"recording; give one --seed for {flag}")
    if a.out:
        _check_out_dir("--out", Path(a.out))
    if a.rrd:
        _check_rrd_file(Path(a.rrd))
    return _parse_seeds(a.seeds) if a.seeds else None


def _unstable_message(e: Exception, overrides: dict[str, Any]) -> str:
    """The twin's diagnosis plus the --set that fixes it: softer belts first (a 1e6 N m/rad belt stays unstable
    even at a 0.2 ms step), else a smaller physics step together with the IMU's input rate (the IMU samples the
    physics, twin/sensors/imu_params.py)."""
    from twin.plant.params import GimbalParams
    g = GimbalParams()
    what = str(e).splitlines()[0].split(";")[0]      # "the simulation went unstable near t = ... s (...)"
    mine = [f"{k}={v}" for k, v in overrides.items()]
    return (f"{what}; make the belts softer (--set model.gimbal.pan_belt_stiffness_nm_rad / "
            f"tilt_belt_stiffness_nm_rad, defaults {g.pan_belt_stiffness_nm_rad:g} / {g.tilt_belt_stiffness_nm_rad:g} "
            "N m/rad) or the physics step smaller (--set model.loop.physics_dt_s=0.0005 --set imu.input_rate_hz=2000)"
            + (f"; this run's --set: {', '.join(mine)}" if mine else ""))


def _run_one(args: tuple) -> dict[str, Any]:
    scenario, controller, duration, seed, overrides, *eis = args
    from twin.run import run
    return run(scenario, controller, duration_s=duration, seed=seed, overrides=overrides,
               eis=True if eis and eis[0] else None, record=False).metrics   # metrics only: no rrd for a long run


def _rerun_command(path: Path) -> str:
    """The command that opens a recording, as it works from this shell: ``rerun`` when it is on PATH, else the one
    installed beside this Python (a venv's bin/, e.g. .venv/bin/rerun after `make run`)."""
    import shlex
    import shutil
    exe = shutil.which("rerun")
    if exe is None:
        beside = Path(sys.executable).parent / "rerun"
        exe = str(beside) if beside.exists() else "rerun"
        try:
            exe = os.path.relpath(exe) if not os.path.relpath(exe).startswith("..") else exe
        except ValueError:
            pass
    else:
        exe = "rerun"
    return f"{shlex.quote(exe)} {shlex.quote(str(path))}"


def _warn(messages) -> None:
    for w in messages or ():
        print(f"ptz-twin: warning: {w}", file=sys.stderr)


def cmd_show(a: argparse.Namespace) -> int:
    """A built-in scenario's file, verbatim (comments included), to start one's own from."""
    from scenarios.loader import SCENARIO_DIR, load
    s = load(a.scenario)          # a name or a path; unknown names are the usual one-line error
    path = Path(s.source) if s.source else SCENARIO_DIR / f"{a.scenario}.toml"
    print(f"# ptz-twin show {a.scenario}: {path}\n# save it (ptz-twin show {a.scenario} > mine.toml), edit it, "
          "run it with `ptz-twin run mine.toml`; every key: README.md, Scenario files")
    print(path.read_text().rstrip("\n"))
    return 0


def cmd_list(_: argparse.Namespace) -> int:
    from scenarios.loader import builtin_names, load
    from twin.run import controllers
    CONTROLLERS = controllers()
    print("scenarios:")
    names = builtin_names()
    w = max(map(len, names))
    for n in names:
        print(f"  {n:<{w}}  {load(n).description}")
    print("controllers:")
    for n, d in CONTROLLERS.items():
        print(f"  {n:<{w}}  {d}")
    return 0


def _collect_sets(pairs) -> dict[str, Any]:
    """The --set assignments as one dict, in order (a later key wins), except ``faults+``: each one appends (one
    table or a list of them), so ``--set 'faults+={...}' --set 'faults+={...}'`` injects both."""
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k == "faults+" and k in out:
            prev = out[k] if isinstance(out[k], list) else [out[k]]
            out[k] = prev + (v if isinstance(v, list) else [v])
        else:
            out[k] = v
    return out


def cmd_run(a: argparse.Namespace) -> int:
    seeds = _check_run_flags(a)      # before importing mujoco (an empty MUJOCO_GL warns on import)
    from scenarios.loader import load
    from controllers.core.overrides import parse_assignment
    from twin.run import controllers, run
    from twin.loop.twin import SimulationUnstableError
    CONTROLLERS = controllers()
    s = load(a.scenario)
    overrides = _collect_sets(parse_assignment(x) for x in a.set or [])
    if a.controller is not None and a.controller not in CONTROLLERS:
        raise UserError(f"unknown controller {a.controller!r}; available: {', '.join(CONTROLLERS)}")
    from twin.loop.recorder import memory_check   # issue 12 sec. 4: refuse before starting what cannot fit
    eis_table = dict(s.eis or {})                  # video, frames and the EIS keep their runs whole (not streamed)
    whole = bool(a.video or a.camera_fps or a.eis or eis_table.pop("enabled", bool(eis_table)))
    if (msg := memory_check(a.duration or s.duration_s, rrd=not a.no_rrd and seeds is None,
                            processes=min(a.jobs or os.cpu_count() or 1, len(seeds)) if seeds else 1,
                            stream=False if whole else None, out_dir=a.out or "runs")):
        raise UserError(msg)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out = Path(a.out) if a.out else Path("runs") / f"{s.name}-{stamp}"
    if not a.out:
        _check_out_dir("the default output folder", out)
    if seeds is not None:
        try:
            return _batch(a, s, overrides, out, seeds)
        except SimulationUnstableError as e:
            raise UserError(_unstable_message(e, overrides)) from None
    spawn = a.spawn
    if spawn and _no_display():
        print("ptz-twin: warning: --spawn: no display (DISPLAY and WAYLAND_DISPLAY are unset), so no viewer; "
              "writing the recording file only", file=sys.stderr)
        spawn = False
    from tqdm import tqdm
    t_start = time.perf_counter()
    bar = tqdm(total=1, unit="tick", desc=s.name, leave=False, disable=a.quiet or not sys.stderr.isatty())

    def progress(i, n):
        bar.total = n
        bar.update(i - bar.n)

    def stage(what):
        bar.set_description(f"{s.name}: {what}")
    try:
        r = run(s, a.controller, duration_s=a.duration, seed=a.seed, overrides=overrides, progress=progress,
                camera_fps=a.camera_fps or 0.0, eis=True if a.eis else None, video=a.video, stage=stage)
    except SimulationUnstableError as e:
        raise UserError(_unstable_message(e, overrides)) from None
    except Exception as e:
        import mujoco
        if (a.camera_fps or a.video) and isinstance(e, mujoco.FatalError):
            flag = "--video" if a.video else f"--camera-fps {a.camera_fps:g}"
            raise UserError(f"{flag}: MuJoCo could not render offscreen with "
                            f"MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} ({str(e).splitlines()[0]}); "
                            "try MUJOCO_GL=egl or MUJOCO_GL=osmesa") from None
        raise
    finally:
        bar.close()
    rrd = False if a.no_rrd else (Path(a.rrd) if a.rrd else True)
    steps = ["metrics", "timeseries", "plots"] + (["recording"] if rrd or spawn else [])
    wbar = tqdm(total=len(steps), unit="file", desc=f"{s.name}: writing", leave=False,
                disable=a.quiet or not sys.stderr.isatty())

    def writing(what):
        wbar.set_description(f"{s.name}: writing {what}")
        wbar.update(steps.index(what) - wbar.n if what in steps else 0)
    try:
        try:
            paths = r.write(out, rrd=rrd, spawn=spawn, progress=writing)
        except RuntimeError as e:   # the viewer started but the stream to it failed: keep the file, lose the viewer
            if not spawn:
                raise
            print(f"ptz-twin: warning: --spawn: the rerun viewer did not connect ({str(e).splitlines()[0]}); "
                  "writing the recording file only", file=sys.stderr)
            paths = r.write(out, rrd=rrd, spawn=False)
    finally:
        wbar.close()
    print(f"ptz-twin run {s.name}  ->  {out}/")
    did = (("hold baseline",) if r.baseline_fine is not None or r.hold_fine is not None else ()) + ("plots",) \
        + (("video",) if "video" in paths else ()) + (("recording",) if "recording" in paths else ())
    print(_summary(r.metrics, time.perf_counter() - t_start, included=did))
    print(f"reproduce it with:  ptz-twin run {paths['scenario']}")
    if "video" in paths:
        print(f"video: {paths['video']}")
    if "recording" in paths:
        print(f"open the recording with:  {_rerun_command(paths['recording'])}")
    sys.stdout.flush()
    _warn(w for w in r.metrics.get("warnings") or () if not w.startswith("no statistics"))   # that one is above
    return 0


#: Flattened metrics.json keys that are settings or bookkeeping, not results: left out of a batch's aggregate
#: (they stay in runs.csv and in each run's metrics).
_NOT_METRICS_PREFIXES = ("seed", "base_seed", "duration_s", "transient_s", "wall_s", "realtime_factor",
                         "image_motion_px.fps", "image_motion_px.width_px", "hold_start_pan_tilt_deg",
                         "desired_out_of_reach.samples", "provenance.", "placement.")


def _is_metric(key: str) -> bool:
    """A result (aggregated over a batch), not a setting: ``key`` is none of _NOT_METRICS_PREFIXES (an entry
    ending in "." is a whole section)."""
    for p in _NOT_METRICS_PREFIXES:
        if key.startswith(p) if p.endswith(".") else (key == p or key.startswith(p + ".")):
            return False
    return True


def _batch(a: argparse.Namespace, s, overrides: dict, out: Path, seeds: list[int]) -> int:
    import csv
    import numpy as np
    from concurrent.futures import as_completed
    from tqdm import tqdm
    jobs = a.jobs or os.cpu_count() or 1
    work = [(s.source or s.name, a.controller, a.duration, seed, overrides, a.eis) for seed in seeds]
    t0 = time.perf_counter()
    bar = tqdm(total=len(work), unit="run", desc=f"{s.name} --seeds {a.seeds}", leave=False,
               disable=a.quiet or not sys.stderr.isatty())
    try:
        if jobs == 1:
            results = []
            for w_ in work:
                results.append(_run_one(w_))
                bar.update(1)
        else:
            with ProcessPoolExecutor(max_workers=jobs) as ex:
                futures = {ex.submit(_run_one, w_): i for i, w_ in enumerate(work)}
                by_index: dict[int, dict] = {}
                for fut in as_completed(futures):
                    by_index[futures[fut]] = fut.result()
                    bar.update(1)
                results = [by_index[i] for i in range(len(work))]
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    flat = [_flat_metrics(m) for m in results]
    all_keys = sorted({k for f in flat for k in f if not k.startswith("provenance.")})
    keys = [k for k in all_keys if _is_metric(k)]
    agg = {}
    for k in keys:
        vals = np.array([f[k] for f in flat if k in f])
        agg[k] = {"median": float(np.median(vals)), "p95": float(np.percentile(vals, 95)), "n": int(len(vals))}
    out.mkdir(parents=True, exist_ok=True)
    warnings = sorted({f"seed {m['seed']}: {w}" for m in results for w in m.get("warnings") or ()})
    from twin.sweep.runner import atomic_path, atomic_write_text   # an interrupt leaves the old file or none
    atomic_write_text(out / "aggregate.json", json.dumps({"scenario": s.name, "seeds": seeds, "jobs": jobs,
                                                          "wall_s": wall, "metrics": agg, "warnings": warnings,
                                                          "runs": results}, indent=2) + "\n")
    with atomic_path(out / "runs.csv") as tmp, open(tmp, "w", newline="") as fh:   # one row per run, every leaf
        cols = ["seed"] + [k for k in all_keys if k != "seed"]
        wr = csv.writer(fh)
        wr.writerow(cols)
        for m, f in zip(results, flat):
            wr.writerow([m["seed"]] + ["" if f.get(k) is None else repr(f[k]) for k in cols[1:]])
    w = max(map(len, keys)) if keys else 6
    print(f"ptz-twin run {s.name} --seeds {a.seeds} --jobs {jobs}: {len(seeds)} runs in {wall:.1f} s  ->  "
          f"{out}/aggregate.json, {out}/runs.csv (one row per run)")
    if not keys or all(m.get("los_error_deg") is None for m in results):   # the rest (lost steps ...) still shows
        why = next((w for w in warnings if "no statistics" in w), warnings[0] if warnings else "every metric is empty")
        print("  no statistics in any run: " + why)
    if keys:
        print(f"  {'metric':<{w}}  {'median':>12}  {'p95':>12}")
        for k in keys:
            print(f"  {k:<{w}}  {agg[k]['median']:>12.4g}  {agg[k]['p95']:>12.4g}")
    sys.stdout.flush()
    _warn(warnings[:5] + ([f"... and {len(warnings) - 5} more in aggregate.json"] if len(warnings) > 5 else []))
    return 0


def cmd_identify(a: argparse.Namespace) -> int:
    from twin.thesis.identify import identify, summary_lines, write_plot
    if a.seed < 0:
        raise UserError(f"--seed {a.seed}: expected an integer >= 0")
    out = Path(a.out) if a.out else Path("runs") / f"identify-{a.axis}-{time.strftime('%Y%m%d-%H%M%S')}"
    _check_out_dir("--out" if a.out else "the default output folder", out)
    r = identify(a.axis, seed=a.seed)
    out.mkdir(parents=True, exist_ok=True)
    json_path, png_path = out / f"identify-{a.axis}.json", out / f"identify-{a.axis}.png"
    json_path.write_text(json.dumps(r.to_json(), indent=2) + "\n")
    write_plot(r, png_path)
    print(json.dumps(r.to_json(), indent=2))      # stdout: the document (pipe it); stderr: the same for people
    print(f"ptz-twin identify --axis {a.axis}  ->  {out}/", file=sys.stderr)
    for line in summary_lines(r):
        print(f"  {line}", file=sys.stderr)
    print(f"  files: {json_path.name} (the fit, SI units in the key names), {png_path.name} (measured rate and fit)",
          file=sys.stderr)
    return 0


class _StageProgress:
    """A tqdm bar on stderr per stage of a long call (``progress(stage, done, total, unit)``, e.g.
    twin/thesis/reproduce.py): the stage's name, done / total in its unit, elapsed time and the ETA (tqdm's, from
    the stage's rate so far), redrawn every second so that the elapsed time moves while a long run computes. Off
    with --quiet or when stderr is not a terminal (the CLI's rule for every bar)."""

    def __init__(self, desc: str, quiet: bool = False, stages: tuple[str, ...] = ()):
        import threading
        self.desc, self.stages, self.bar, self.stage = desc, stages, None, None
        self.disabled = quiet or not sys.stderr.isatty()
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._beat, daemon=True)

    def _beat(self):
        while not self.stop.wait(1.0):
            with self.lock:
                if self.bar is not None:
                    self.bar.refresh()

    def __call__(self, stage: str, done: float, total: float, unit: str) -> None:
        from tqdm import tqdm
        if self.disabled:
            return
        with self.lock:
            if stage != self.stage:
                if self.bar is not None:
                    self.bar.close()
                k = f" {self.stages.index(stage) + 1}/{len(self.stages)}" if stage in self.stages else ""
                self.stage = stage
                self.bar = tqdm(total=total, desc=f"{self.desc}{k}: {stage}", unit=unit, leave=False,
                                bar_format="{desc}: {percentage:3.0f}%|{bar:20}| {n:.0f}/{total:.0f} {unit} "
                                           "[{elapsed} elapsed, ETA {remaining}]")
            self.bar.total = total
            self.bar.n = done
            self.bar.refresh()      # now, not at tqdm's next redraw: a stage's steps are seconds to minutes apart

    def __enter__(self):
        if not self.disabled:
            self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        if self.thread.is_alive():
            self.thread.join()
        with self.lock:
            if self.bar is not None:
                self.bar.close()
        return False


def cmd_reproduce(a: argparse.Namespace) -> int:
    from twin.thesis.reproduce import STAGES, reproduce
    out = Path(a.out) if a.out else Path("runs") / f"reproduce-{time.strftime('%Y%m%d-%H%M%S')}"
    _check_out_dir("--out" if a.out else "the default output folder", out)
    print(f"ptz-twin reproduce: the thesis' experiments on the twin ({'quick' if a.quick else 'full'} runs; "
          f"the full set takes several minutes on 2 cores) -> {out}/", file=sys.stderr)
    with _StageProgress("reproduce", a.quiet, STAGES) as progress:
        path = reproduce(out, quick=a.quick, progress=progress)
    print(f"report: {path}")
    return 0


def _check_sweep_flags(a: argparse.Namespace, kind: str) -> Path:
    """The flags of ``sweep`` / ``tune``; the output folder (default runs/<spec name>/: the same command resumes)."""
    if a.jobs is not None and a.jobs < 1:
        raise UserError(f"--jobs {a.jobs}: expected a number of processes >= 1")
    if getattr(a, "trials", None) is not None and a.trials < 1:
        raise UserError(f"--trials {a.trials}: expected a number of trials >= 1")
    if a.ray is not None and not a.ray.strip():
        raise UserError("--ray '': expected local, auto or a cluster address HOST:PORT")
    if a.ray is not None:
        import importlib.util
        from twin.sweep.runner import BackendError, parse_ray_address
        try:
            parse_ray_address(a.ray)
        except BackendError as e:
            raise UserError(str(e)) from None
        if importlib.util.find_spec("ray") is None:
            raise UserError(f"--ray {a.ray}: Ray is not installed; pip install 'ptz-twin[ray]'")
    out = Path(a.out) if a.out else Path("runs") / f"{kind}-{Path(a.spec).stem}"
    _check_out_dir("--out" if a.out else "the default output folder", out)
    return out


def _interrupted(kind: str, a: argparse.Namespace, out: Path, exc: BaseException | None = None) -> int:
    """Ctrl-C or SIGTERM (``exc`` a twin.sweep.runner.Terminated): every file in ``out`` is whole (each is written to
    a temporary name and renamed) and the workers are ended; say how to resume, with every flag that was given
    (``--trials`` changes the result)."""
    import shlex
    from twin.sweep.runner import Terminated
    term = isinstance(exc, Terminated)
    n = len(list((out / "runs").glob("*.json"))) if (out / "runs").is_dir() else 0
    cmd = ["ptz-twin", kind, str(a.spec)]
    if a.jobs is not None:
        cmd += ["--jobs", str(a.jobs)]
    if a.ray is not None:
        cmd += ["--ray", a.ray]
    cmd += ["--out", str(out)]
    if getattr(a, "trials", None) is not None:
        cmd += ["--trials", str(a.trials)]
    if a.quiet:
        cmd.append("--quiet")
    print(f"\nptz-twin {kind}: interrupted{' (SIGTERM)' if term else ''}; {n} finished runs kept in {out}/runs/ "
          f"(no partial file). The same command resumes: {shlex.join(cmd)}", file=sys.stderr)
    return 143 if term else 130     # 128 + SIGTERM / SIGINT, what a shell reports for a command ended by it


def cmd_sweep(a: argparse.Namespace) -> int:
    out = _check_sweep_flags(a, "sweep")
    from twin.sweep.spec import load_sweep
    from twin.sweep.runner import BackendError, run_sweep, sigterm_as_interrupt
    spec = load_sweep(a.spec)
    try:
        with sigterm_as_interrupt():      # `timeout`, `kill`: as Ctrl-C (workers ended, finished runs kept), status 143
            report, paths = run_sweep(spec, out, jobs=a.jobs, ray=a.ray,
                                      progress=not a.quiet and sys.stderr.isatty())
    except KeyboardInterrupt as e:
        return _interrupted("sweep", a, out, e)
    except BackendError as e:         # --jobs that cannot fit, --ray that cannot connect: nothing was written
        raise UserError(str(e)) from None
    print(f"ptz-twin sweep {a.spec}: {len(report.rows)} runs ({report.ran} run now, {report.reused} from before, "
          f"{report.baselines_ran} hold baselines)  ->  {out}/")
    table = paths["summary"].read_text().split("## Configurations")[0]
    print("\n".join("  " + line for line in table.splitlines() if line.startswith("|")))
    plots = sorted((out / "plots").glob("*.png")) if (out / "plots").is_dir() else []
    print(f"results: {paths['results']}  aggregate: {paths['aggregate']}  "
          + (f"plots: {out / 'plots'}/ ({len(plots)})" if plots else "plots: none (no metric with values)"))
    return 0


def cmd_tune(a: argparse.Namespace) -> int:
    out = _check_sweep_flags(a, "tune")
    from twin.sweep.spec import load_tune
    from twin.sweep.tune import run_tune
    from twin.sweep.runner import BackendError, make_tasks, plan_workers, ray_connection, sigterm_as_interrupt
    spec = load_tune(a.spec)
    try:
        with sigterm_as_interrupt():      # `timeout`, `kill`: as Ctrl-C (workers ended, finished runs kept), status 143
            # the most runs at once: one trial's (scenarios x seeds) or the held-out check's (2 configurations)
            tasks = make_tasks(spec.scenarios, [spec.controller], [dict(spec.overrides)], spec.seeds, spec.duration_s)
            batch = max(len(tasks), 2 * len(spec.scenarios) * len(spec.holdout_seeds))
            jobs = plan_workers(a.jobs, a.ray, batch, max(t.duration_s for t in tasks), out)
            with ray_connection(a.ray, jobs):     # connected before run_tune writes anything
                r = run_tune(spec, out, jobs=jobs, ray=a.ray, trials=a.trials,
                             progress=not a.quiet and sys.stderr.isatty())
    except KeyboardInterrupt as e:
        return _interrupted("tune", a, out, e)
    except BackendError as e:         # --jobs that cannot fit, --ray that cannot connect: nothing was written
        raise UserError(str(e)) from None
    print(f"ptz-twin tune {a.spec}: {r.trials_complete} trials ({r.trials_pruned} pruned); best cost "
          f"{r.best_cost:.4g} (trial {r.best_trial}), hand design {r.hand_cost:.4g}  ->  {out}/")
    print(f"best parameters: {r.paths['best']}   report: {r.paths['report']}")
    return 0


def cmd_faults(a: argparse.Namespace) -> int:
    """Every fault of the catalogue alone on a scenario (twin/faults/campaign.py): faults.json + the table."""
    if a.seed < 0:
        raise UserError(f"--seed {a.seed}: expected an integer >= 0")
    if a.start is not None and not (math.isfinite(a.start) and a.start >= 0):
        raise UserError(f"--start {a.start:g}: expected a time >= 0 s")
    if a.jobs < 1:
        raise UserError(f"--jobs {a.jobs}: expected a number of processes >= 1")
    out = Path(a.out) if a.out else Path("runs") / f"faults-{a.controller}-{time.strftime('%Y%m%d-%H%M%S')}"
    _check_out_dir("--out" if a.out else "the default output folder", out)
    from scenarios.loader import load
    from twin.faults import campaign
    from twin.faults.catalogue import fault_kinds
    from twin.loop.twin import SimulationUnstableError
    from twin.run import controllers
    if a.controller not in controllers():
        raise UserError(f"unknown controller {a.controller!r}; available: {', '.join(controllers())}")
    load(a.scenario)
    kinds = [k.strip() for k in a.kinds.split(",")] if a.kinds is not None else None
    if kinds is not None and not all(kinds):
        raise UserError(f"--kinds {a.kinds!r}: expected a comma list of fault kinds (available: "
                        f"{', '.join(fault_kinds())}); leave --kinds out for the whole catalogue")
    unknown = [k for k in kinds or () if k not in fault_kinds()]
    if unknown:
        raise UserError(f"--kinds: unknown fault kind {unknown[0]!r}; available: {', '.join(fault_kinds())}")
    say = (lambda k: None) if a.quiet else (lambda k: print(f"  {k} ...", file=sys.stderr, flush=True))
    from controllers.core.overrides import parse_assignment
    overrides = _collect_sets(parse_assignment(x) for x in a.set or [])
    if "faults" in overrides or "faults+" in overrides:
        raise UserError("--set faults=...: the campaign injects each kind alone (--kinds chooses them); `ptz-twin run"
                        " --set faults=...` runs a fault list")
    if a.thermal_calibration:                 # the unit's gyro tempco from a still temperature sweep (docs/faults.md)
        if a.controller != "predictive":
            raise UserError(f"--thermal-calibration: only the predictive stack compensates the gyro's temperature; "
                            f"not {a.controller!r}")
        from twin.faults.thermal import thermal_calibration
        from twin.run import resolve_scenario, scenario_twin_config
        imu = scenario_twin_config(resolve_scenario(a.scenario, seed=a.seed)).imu   # the scenario's own unit
        key = "controller.predictive.gyro_tempco_sensor_rad_s_per_c"
        if key in overrides:
            raise UserError(f"--thermal-calibration and --set {key}: give one of them (the calibration computes it)")
        overrides[key] = list(thermal_calibration(imu, seed=a.seed))
    try:
        rows = campaign.run_campaign(a.scenario, a.controller, seed=a.seed, kinds=kinds, start_s=a.start,
                                     progress=say, jobs=a.jobs, overrides=overrides)
    except SimulationUnstableError as e:      # the fault-free run itself
        raise UserError(_unstable_message(e, overrides)) from None
    paths = campaign.write(rows, out)
    print(campaign.table(rows), end="")
    print(f"ptz-twin faults  ->  {paths['json']}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="ptz-twin", description=__doc__.splitlines()[0].replace("``", ""))
    p.add_argument("--version", action="version", version=f"ptz-twin {_version()}")
    sub = p.add_subparsers(dest="command", required=True)
    p.subcommands = sub.choices      # name -> its parser (main names the subcommand in an error)
    sub.add_parser("list", help="the scenarios and controllers").set_defaults(func=cmd_list)
    sh = sub.add_parser("show", help="print a scenario's TOML file (a built-in name or a path), to start your own from",
                        description="Print a scenario file verbatim, comments included: "
                        "`ptz-twin show boat > mine.toml`, edit, `ptz-twin run mine.toml`.")
    sh.add_argument("scenario", help="a built-in scenario name (see `ptz-twin list`) or a path to a .toml file")
    sh.set_defaults(func=cmd_show)
    r = sub.add_parser("run", help="run a scenario (name or path to a .toml file)",
                       description="Run one scenario (or a batch over seeds) and write metrics.json, "
                       "scenario.resolved.toml, timeseries.csv, the PNG plots and recording.rrd into --out; prints "
                       "a summary and the command that reproduces it.")
    r.add_argument("scenario", help="a built-in scenario name (see `ptz-twin list`) or a .toml file "
                   "(start from `ptz-twin show boat > mine.toml`)")
    r.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    r.add_argument("--seed", type=int, help="random seed (default: the scenario's)")
    r.add_argument("--seeds", help="batch over seeds, e.g. 0-19 or 1,5,7; writes aggregate.json (median and p95 of "
                   "each metric) and runs.csv (one row per run), no plots or recording")
    r.add_argument("--jobs", type=int, help="parallel processes for --seeds (default: all cores)")
    r.add_argument("--controller", help="controller name (see `ptz-twin list`)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a parameter, e.g. "
                   "model.gimbal.tilt_ratio=4 or controller.estimator.kind=complementary (repeatable)")
    r.add_argument("--out", help="output folder (default runs/<scenario>-<time>/)")
    rec = r.add_mutually_exclusive_group()
    rec.add_argument("--rrd", help="write the rerun recording to this file (default <out>/recording.rrd)")
    rec.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    r.add_argument("--spawn", action="store_true", help="open the rerun viewer")
    r.add_argument("--camera-fps", type=float, help="also render the camera's view into the recording at this rate "
                   "(MuJoCo offscreen, headless; ~3 ms per 320x240 frame)")
    r.add_argument("--video", action="store_true", help="also write video.mp4: tele and wide view, held still | "
                   "stabilized | stabilized + EIS, with time and px/frame (renders a hold run too; docs/video.md)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--eis", action="store_true", help="run the MCPU's electronic image stabilization too (crop per "
                   "frame; the scenario's [eis] table or the defaults, --set eis.margin_fraction=0.15 ...)")
    r.set_defaults(func=cmd_run)
    i = sub.add_parser("identify", help="the thesis' step identification (sec. 6.2) on one axis",
                       description="Send a velocity-command step to one axis with the base still, record the gyro "
                       "rate about that axis at 500 Hz and fit the thesis' model e^(-Ts) a/(s+a) (Fig. 6.5) by "
                       "least squares; prints a and T beside the thesis' values and writes identify-<axis>.json and "
                       "identify-<axis>.png (measured rate and fit).")
    i.add_argument("--axis", choices=("pan", "tilt"), required=True, help="the axis to step")
    i.add_argument("--seed", type=int, default=0, help="random seed of the sensors' noise (default 0)")
    i.add_argument("--out", help="output folder (default runs/identify-<axis>-<time>/)")
    i.set_defaults(func=cmd_identify)
    f = sub.add_parser("faults", help="inject every fault of the catalogue alone; table + faults.json",
                       description="Run the scenario once fault-free, then once per fault kind with that fault "
                       "alone (docs/faults.md): peak LOS error, recovery time, lost steps, whether the controller "
                       "detected it. Prints the table and writes faults.json.")
    f.add_argument("--controller", default="predictive", help="controller name (default predictive)")
    f.add_argument("--scenario", default="boat", help="scenario name or .toml path (default boat)")
    f.add_argument("--seed", type=int, default=0, help="random seed of every run (default 0)")
    f.add_argument("--kinds", help="comma list of fault kinds, e.g. imu_stuck,encoder_spike (default: the whole "
                   "catalogue; docs/faults.md lists it)")
    f.add_argument("--start", type=float, help="fault start [s] (default: 2 s after the still start and fade-in)")
    f.add_argument("--jobs", type=int, default=1, help="parallel processes for the faulted runs (default 1)")
    f.add_argument("--out", help="output folder (default runs/faults-<controller>-<time>/)")
    f.add_argument("--quiet", action="store_true", help="no progress lines")
    f.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a parameter of every run, as for "
                   "`ptz-twin run`, e.g. --set controller.calibration.gyro_sensitivity=false")
    f.add_argument("--thermal-calibration", action="store_true",
                   help="predictive with its unit's gyro temperature coefficient (a factory thermal calibration)")
    f.set_defaults(func=cmd_faults)
    q = sub.add_parser("reproduce", help="run the thesis' experiments and write a side-by-side report",
                       description="Run the thesis' identification, closed-loop experiments, reference-generator "
                       "checks and the tilt study on the twin and write report.md (the thesis' claim, the twin's "
                       "number and a verdict per row), reproduce.json and the figures. The full set takes several "
                       "minutes on 2 cores (a progress bar per stage shows the ETA); --quick about a minute.")
    q.add_argument("--out", help="output folder (default runs/reproduce-<time>/)")
    q.add_argument("--quick", action="store_true", help="shorter runs, the same code (for tests; its numbers are "
                   "not the report's)")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=cmd_reproduce)
    for name, help_, func in (("sweep", "scenarios x controllers x parameter grid x seeds from a spec (docs/sweeps.md)",
                                cmd_sweep),
                               ("tune", "tune controller parameters with Optuna against a declared cost (docs/sweeps.md)",
                                cmd_tune)):
        w = sub.add_parser(name, help=help_, description=help_[0].upper() + help_[1:] + "; examples in "
                           "scenarios/sweeps/.")
        w.add_argument("spec", help="the spec file (.toml), e.g. scenarios/sweeps/sea-states.toml")
        w.add_argument("--jobs", type=int, help="parallel runs (default: all cores; at most one per run to do, "
                       "refused when they cannot fit in memory; with --ray local: its CPUs; a cluster ignores it)")
        w.add_argument("--ray", metavar="ADDRESS|auto|local", help="run on Ray: local starts it here, auto or "
                       "HOST:PORT joins a running cluster, ray://HOST:PORT as a Ray Client "
                       "(pip install 'ptz-twin[ray]')")
        w.add_argument("--out", help=f"output folder (default runs/{name}-<spec name>/; the same folder resumes)")
        if name == "tune":
            w.add_argument("--trials", type=int, help="total number of trials (default: the spec's trials)")
        w.add_argument("--quiet", action="store_true", help="no progress bar")
        w.set_defaults(func=func)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:      # named by the subcommand's own parser: "(see `ptz-twin show --help`)", not the top level's
        parser.subcommands.get(args.command, parser).error(f"unrecognized arguments: {' '.join(extra)}")
    import logging
    # dm_control logs "WARNING:absl:Nan, Inf or huge value in QACC" before the twin raises SimulationUnstableError,
    # which the CLI reports as its one line (errors from absl still show)
    logging.getLogger("absl").setLevel(logging.ERROR)
    from scenarios.loader import ScenarioError
    from controllers.core.overrides import OverrideError
    from controllers.core.validation import ParameterError
    try:
        if isinstance(getattr(args, "out", None), str) and not args.out.strip():
            raise UserError(f"--out {args.out!r}: expected a folder (leave --out out for the default under runs/)")
        status = args.func(args)
        sys.stdout.flush()      # a closed pipe shows here, not at the interpreter's exit
        return status
    except (UserError, ScenarioError, OverrideError, ParameterError) as e:
        print(f"ptz-twin: error: {' '.join(str(e).split())}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:
        # the reader went away (`ptz-twin list | head`): stop quietly; point stdout at /dev/null so that the
        # interpreter's final flush does not print "Exception ignored ... BrokenPipeError" (Python docs, signal).
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
