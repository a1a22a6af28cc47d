"""Everything the CLI does, as one Python call::

    import twin.run
    result = twin.run.run("boat", controller="thesis", duration_s=20, seed=1)
    result.metrics["los_error_deg"]["rms"]; result.ticks["pan_encoder_rad"]
    result.write("runs/boat-demo", rrd=True)

``controller`` is a registered name (:func:`controllers`, controllers/registry.py) or any object with the ``controllers.core.interface.Controller``
method ``step(imu, encoders, t_s) -> Command``.

The desired attitude is fixed in NED: roll and pitch as given, yaw = the vessel's heading (the base's mean heading,
:func:`vessel_heading_rad`) + ``[desired] yaw_deg``. The gimbal must reach it: the desired pitch and the initial
tilt are checked against the tilt range (GimbalParams, overrides applied) before anything runs, and a desired axis
that the base's motion carries out of reach during the run is counted (``metrics["desired_out_of_reach"]``) and
warned about (``metrics["warnings"]``).

The held-still baseline (``los_error_hold_deg``, ``attenuation_db``) is the same base motion with the camera held
(HoldController) from pan/tilt that point it exactly along the desired axis at t = 0, so it measures what the
motion alone does to the line of sight, never a start-up offset.

``RunResult.write`` puts beside metrics.json a ``scenario.resolved.toml``: the whole scenario as run (base table
with its seed, overrides merged, controller, duration, seed, every default explicit) and a ``[provenance]`` table;
``ptz-twin run <out>/scenario.resolved.toml`` reproduces metrics.json (all but the wall-clock figures).
"""
from __future__ import annotations

import functools
import json
import math
import subprocess
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from controllers.core.interface import HoldController
from controllers.registry import ControllerContext, make, registry
from controllers.core.units import DEG
from controllers.pointing.axis import pan_tilt_from_axis
from scenarios.loader import Scenario, ScenarioError, dump, load
from twin.evaluation.metrics import DEFAULT_TRANSIENT_S, attenuation_db, compute_metrics, desired_out_of_reach
from twin.plant import frames
from twin.plant.model import ModelConfig, MountParams
from controllers.core.overrides import OverrideError, apply_overrides
from twin.loop.twin import Twin, TwinConfig
from twin.oracle import OracleTruth  # registers the 'oracle' controller
from twin.drives.stepper import ramp_limits
from twin.outputs.timeseries import write_timeseries_csv



def controllers() -> dict[str, str]:
    """Registered controller names -> one-line descriptions (controllers/registry.py)."""
    return {n: r.description for n, r in registry().items()}


@dataclass
class RunResult:
    scenario: Scenario
    controller: str
    metrics: dict[str, Any]
    ticks: dict[str, np.ndarray]
    fine: dict[str, np.ndarray]
    imu: dict[str, np.ndarray]
    diagnostics: dict[str, np.ndarray]
    meta: dict[str, Any] = field(default_factory=dict)
    camera_frames: tuple[np.ndarray, np.ndarray] | None = None
    #: the held-still baseline's 200 Hz truth (same columns as ``fine``), None when no baseline ran
    baseline_fine: dict[str, np.ndarray] | None = None

    def resolved_scenario(self) -> dict[str, Any]:
        """The scenario exactly as run, as the TOML table ``scenario.resolved.toml`` holds (scenarios/loader.py
        ``dump``) with its ``[provenance]``."""
        prov = {k: v for k, v in self.metrics.get("provenance", {}).items()
                if v is not None and k not in ("base", "overrides")}      # those two are the file's own tables
        return dump(replace(self.scenario, controller=self.controller), provenance=prov)

    def write(self, out_dir: str | Path, rrd: bool | str | Path = True, plots: bool = True, spawn: bool = False,
              progress: Callable[[str], None] | None = None) -> dict[str, Path]:
        """metrics.json, scenario.resolved.toml, timeseries.csv, PNG plots and (by default) recording.rrd into
        out_dir. ``progress(what)`` is called before each of them ("metrics", "plots", "recording", ...)."""
        import tomli_w
        say = progress or (lambda what: None)
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {"metrics": out / "metrics.json", "scenario": out / RESOLVED_NAME, "timeseries": out / "timeseries.csv"}
        say("metrics")
        paths["metrics"].write_text(json.dumps(self.metrics, indent=2, allow_nan=False) + "\n")
        paths["scenario"].write_text(_RESOLVED_HEADER + tomli_w.dumps(self.resolved_scenario()))
        say("timeseries")
        write_timeseries_csv(paths["timeseries"], self.ticks, self.diagnostics)
        if plots:
            say("plots")
            from twin.outputs.plots import write_plots
            for p in write_plots(self.ticks, self.fine, self.imu, self.meta, out, baseline_fine=self.baseline_fine):
                paths[p.stem] = p
        if rrd or spawn:
            say("recording")
            from twin.outputs.recording import write_recording
            target = out / "recording.rrd" if rrd is True or not rrd else Path(rrd)
            paths["recording"] = write_recording(target, self.ticks, self.fine, self.imu, self.meta, spawn=spawn,
                                                 camera_frames=self.camera_frames)
        return paths


RESOLVED_NAME = "scenario.resolved.toml"
_RESOLVED_HEADER = ("# Written by ptz-twin run: the scenario exactly as it ran (every default explicit, the --set overrides\n"
                    "# merged into [overrides]). `ptz-twin run THIS_FILE` reproduces metrics.json; [provenance] is\n"
                    "# informational (ignored on load).\n")


def package_version() -> str | None:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("ptz-twin")
    except PackageNotFoundError:
        return None


@functools.cache
def git_commit() -> str | None:
    """The source tree's commit (with "-dirty" when it has uncommitted changes), None outside a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=5)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
        return head.stdout.strip() + ("-dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _split_overrides(overrides: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    twin_o = {k: v for k, v in overrides.items() if not k.startswith("controller.")}
    ctrl_o = {k[len("controller."):]: v for k, v in overrides.items() if k.startswith("controller.")}
    return twin_o, ctrl_o


def check_reachable(s: Scenario, gimbal) -> None:
    """The desired pitch and the initial tilt within the gimbal's tilt range (GimbalParams.tilt_min_rad ..
    tilt_max_rad, the model's joint range), else a ScenarioError naming the file, the key and the range in degrees.
    On a level base the desired pitch is the tilt that holds it (eq. 5.1); a joint experiment's reference is checked
    by the experiment itself."""
    where = s.source or s.name
    lo, hi = gimbal.tilt_min_rad, gimbal.tilt_max_rad
    rng = f"the tilt range [{lo / DEG:g}, {hi / DEG:g}] deg (twin/plant/params.py GimbalParams)"
    checks = [("[initial] tilt_deg", s.initial_tilt_rad)]
    if s.experiment is None:
        checks.insert(0, ("[desired] pitch_deg", s.desired_euler_rad[1]))
    for key, v in checks:
        if not lo - 1e-12 <= v <= hi + 1e-12:
            raise ScenarioError(f"{where}: {key} = {v / DEG:g} is not allowed; expected an angle within {rng}")


def twin_config(s: Scenario, overrides: dict[str, Any]) -> TwinConfig:
    mount = MountParams(lever_arm_frd_m=s.lever_arm_frd_m)
    probe = apply_overrides(TwinConfig(model=ModelConfig(mount=mount)),
                            {k: v for k, v in overrides.items() if not k.startswith("initial_")})
    check_reachable(s, probe.model.gimbal)
    cfg = replace(probe, initial_pan_rad=s.initial_pan_rad, initial_tilt_rad=s.initial_tilt_rad)
    return apply_overrides(cfg, {k: v for k, v in overrides.items() if k.startswith("initial_")})


def vessel_heading_rad(base) -> float:
    """The vessel's heading: the base's mean heading at t = 0 (BaseTrajectory.mean_motion: the boat's mean course,
    a program's start pose). The desired yaw is relative to it."""
    return float(base.mean_motion(np.zeros(1)).euler_rad[0, 2])


def _camera_yaw_rad(twin: Twin) -> float:
    """The camera's heading at power-on (the controllers' yaw starts at 0 there, eq. 4.29)."""
    import mujoco
    mujoco.mj_kinematics(twin.m, twin.d)
    return float(frames.euler_from_R_ned_from_frd(twin.body_R_ned_from_frd("tilt"))[2])


def pointing_at_desired(twin: Twin, desired_euler_ned_rad: tuple[float, float, float]) -> tuple[float, float]:
    """(pan, tilt) [rad] that put the optical axis on the desired one with the base at its t = 0 pose: the desired
    axis in chassis coordinates, pan* = atan2(u_y, u_x), tilt* = asin(-u_z) (controllers/pointing/axis.py), tilt
    clamped to the joint range."""
    import mujoco
    mujoco.mj_kinematics(twin.m, twin.d)
    u_ned = frames.R_ned_from_frd_from_euler(np.asarray(desired_euler_ned_rad, dtype=float))[:, 0]
    pan, tilt = pan_tilt_from_axis(twin.body_R_ned_from_frd("chassis").T @ u_ned)
    g = twin.config.model.gimbal
    return pan, min(max(tilt, g.tilt_min_rad), g.tilt_max_rad)


def make_controller(name: str, s: Scenario, overrides: dict[str, Any], desired_fn: Callable | None,
                    period_s: float = 0.05, truth: Any = None, drive=None,
                    desired_euler_rad: tuple[float, float, float] | None = None):
    """A registered controller configured for scenario s (overrides apply to its config dataclass). ``truth``
    (twin/oracle.py OracleTruth) is handed to the factories; only the oracle reads it. ``desired_euler_rad``: the
    desired attitude in the controller's frame (yaw relative to its power-on heading; default the scenario's)."""
    des = tuple(s.desired_euler_rad if desired_euler_rad is None else desired_euler_rad)
    ctx = ControllerContext(desired_euler_rad=des, desired_fn=desired_fn,
                            reference_fn=s.experiment.reference if s.experiment is not None else None,
                            period_s=period_s, scenario=s.name, truth=truth,
                            drive_limits=None if drive is None else {a: ramp_limits(getattr(drive, a)) for a in ("pan", "tilt")},
                            command_latency_s=0.008 if drive is None else drive.command_latency_s)
    return make(name, ctx, overrides)


def _truth_desired_fn(s: Scenario, base) -> Callable[[float], tuple[float, float, float]]:
    """Desired camera attitude in NED for the LOS truth: yaw relative to the vessel's heading."""
    if s.experiment is not None:
        exp = s.experiment
        return lambda t: exp.desired_euler(t)
    r, p, y = s.desired_euler_rad
    yaw = y + vessel_heading_rad(base)
    return lambda t: (r, p, yaw)


def _wrap_pi(x: float) -> float:
    return (x + math.pi) % (2.0 * math.pi) - math.pi


def _settle_text(s: Scenario) -> str:
    keys = [f"{k} = {s.base[k]:g} s" for k in ("start_still_s", "fade_in_s", "start_dwell_s") if k in s.base]
    return f"the base's start-up, [base] {' + '.join(keys)}, plus " if keys else ""


def run(scenario: Scenario | str | Path, controller: str | Any | None = None, *, duration_s: float | None = None,
        seed: int | None = None, overrides: dict[str, Any] | None = None, baseline: bool = True,
        progress: Callable[[int, int], None] | None = None, camera_fps: float = 0.0,
        stage: Callable[[str], None] | None = None) -> RunResult:
    """Run a scenario; ``camera_fps`` > 0 also renders the camera's view for the recording (slower).

    ``progress(i, n)`` counts the controller ticks of the stabilized run and then of the held-still baseline (n is
    their sum); ``stage(what)`` is called as each starts ("stabilized run", "hold baseline")."""
    s = scenario if isinstance(scenario, Scenario) else load(scenario)
    extra = dict(overrides or {})
    s = replace(s, duration_s=duration_s if duration_s is not None else s.duration_s,
                seed=seed if seed is not None else s.seed, overrides={**s.overrides, **extra})
    if not (math.isfinite(s.duration_s) and s.duration_s > 0):
        raise OverrideError(f"duration_s = {s.duration_s!r} is not allowed; expected a finite number > 0")
    twin_o, ctrl_o = _split_overrides(s.overrides)
    cfg = twin_config(s, twin_o)
    base = s.make_base()
    twin = Twin(cfg, base, seed=s.seed)
    desired = _truth_desired_fn(s, base)
    # The controllers' yaw starts at 0 at power-on (eq. 4.29): their desired yaw is the NED one minus the camera's
    # heading as built (the base's yaw at t = 0 plus the initial pan; exact on a level base, and every built-in
    # scenario starts level: then it is yaw_deg - pan_deg); their estimate plus the camera's measured power-on
    # heading is NED.
    yaw_cam0 = _camera_yaw_rad(twin)
    yaw_built = float(base.sample(np.zeros(1)).euler_rad[0, 2]) + cfg.initial_pan_rad
    des_ctrl = (s.desired_euler_rad[0], s.desired_euler_rad[1], _wrap_pi(desired(0.0)[2] - yaw_built))
    name = controller if isinstance(controller, str) else (getattr(controller, "name", type(controller).__name__)
                                                           if controller is not None else s.controller)
    if controller is None or isinstance(controller, str):
        ctrl = make_controller(name, s, ctrl_o, s.experiment.desired_euler if s.experiment else None,
                               period_s=cfg.model.loop.controller_dt_s, truth=OracleTruth(twin, base, desired),
                               drive=cfg.model.drive, desired_euler_rad=des_ctrl)
    elif ctrl_o:
        raise OverrideError(f"controller.* overrides ({', '.join(sorted(ctrl_o))}) apply to registered controllers "
                            f"only; configure your {type(controller).__name__} object directly")
    else:
        ctrl = controller
    g = cfg.model.gimbal
    transient = s.settle_s + min(DEFAULT_TRANSIENT_S, s.duration_s / 4)
    with_baseline = baseline and name != "hold" and s.base.get("kind", "still") != "still" and s.experiment is None
    meta = {"scenario": s.name, "seed": s.seed, "duration_s": s.duration_s, "controller": name,
            "experiment": s.experiment.meta() if s.experiment else None, "base": base.describe(),
            "statistics_from_s": transient, "tilt_range_rad": (g.tilt_min_rad, g.tilt_max_rad)}
    n_ticks = int(round(s.duration_s / cfg.model.loop.controller_dt_s))
    total = n_ticks * (2 if with_baseline else 1)

    def part(offset: int):
        return None if progress is None else (lambda i, n: progress(offset + i, total))
    if with_baseline:      # at the base's t = 0 pose, before the run moves it
        pan0, tilt0 = pointing_at_desired(twin, desired(0.0))
    if stage is not None:
        stage("stabilized run")
    t0 = time.perf_counter()
    rec = twin.run(ctrl, s.duration_s, desired_fn=desired, progress=part(0), camera_fps=camera_fps)
    wall = time.perf_counter() - t0
    if s.experiment is None:
        rec.ticks["est_euler_rad"][:, 2] += yaw_cam0
    metrics = {"scenario": s.name, "seed": s.seed, "base_seed": s.base.get("seed", s.seed),
               "duration_s": s.duration_s, "controller": name,
               "wall_s": wall, "realtime_factor": s.duration_s / wall if wall > 0 else None,
               "placement": rec.placement}
    metrics.update(compute_metrics(rec.ticks, rec.fine, meta, transient_s=transient))
    warnings: list[str] = []
    if metrics["los_error_deg"] is None:
        warnings.append(f"no statistics: the run ends at {s.duration_s:g} s, before the statistics window opens at "
                        f"{transient:g} s ({_settle_text(s)}a {transient - s.settle_s:g} s controller start-up); "
                        f"run longer than {transient:g} s")
    if s.experiment is None:
        reach = desired_out_of_reach(rec.fine, g.tilt_min_rad, g.tilt_max_rad)
        metrics["desired_out_of_reach"] = reach
        if reach["samples"]:
            warnings.append(f"the desired axis left the gimbal's reachable set (tilt [{g.tilt_min_rad / DEG:g}, "
                            f"{g.tilt_max_rad / DEG:g}] deg relative to the base) for {reach['duration_s']:.2f} s of "
                            f"the run, first at t = {reach['first_s']:.2f} s, up to {reach['max_beyond_deg']:.2f} deg "
                            "beyond: the LOS error there is the gimbal's reach, not the stabilizer")
    metrics["attenuation_db"] = None
    metrics["attenuation_jitter_db"] = None
    baseline_fine = None
    if with_baseline:
        if stage is not None:
            stage("hold baseline")
        hold = Twin(replace(cfg, initial_pan_rad=pan0, initial_tilt_rad=tilt0), base, seed=s.seed)
        hrec = hold.run(HoldController(cfg.model.loop.controller_dt_s), s.duration_s, desired_fn=desired,
                        progress=part(n_ticks))
        hm = compute_metrics(hrec.ticks, hrec.fine, meta, transient_s=transient)
        metrics["los_error_hold_deg"] = hm["los_error_deg"]
        metrics["los_jitter_hold_deg"] = hm["los_jitter_deg"]
        metrics["hold_start_pan_tilt_deg"] = [pan0 / DEG, tilt0 / DEG]
        if hm["los_error_deg"] and metrics["los_error_deg"]:
            metrics["attenuation_db"] = attenuation_db(hm["los_error_deg"]["rms"], metrics["los_error_deg"]["rms"])
        if hm["los_jitter_deg"] and metrics["los_jitter_deg"]:
            metrics["attenuation_jitter_db"] = attenuation_db(hm["los_jitter_deg"]["rms"],
                                                              metrics["los_jitter_deg"]["rms"])
        baseline_fine = hrec.fine
    metrics["warnings"] = warnings
    metrics["provenance"] = {"package_version": package_version(), "git_commit": git_commit(),
                             "scenario_file": s.source or None, "overrides_set": extra or None,
                             "overrides": s.overrides or None, "base": s.base,
                             "python_controller": None if controller is None or isinstance(controller, str)
                             else f"{type(controller).__module__}.{type(controller).__qualname__}"}
    return RunResult(s, name, metrics, rec.ticks, rec.fine, rec.imu, rec.diagnostics, meta, rec.camera_frames,
                     baseline_fine)
