"""Everything the CLI does, as one Python call::

    import twin.run
    result = twin.run.run("boat", controller="thesis", duration_s=20, seed=1)
    result.metrics["los_error_deg"]["rms"]; result.ticks["pan_encoder_rad"]
    result.write("runs/boat-demo", rrd=True)

``controller`` is a registered name (:func:`controllers`, controllers/registry.py) or any object with the ``controllers.core.interface.Controller``
method ``step(imu, encoders, t_s) -> Command``.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from controllers.core.interface import HoldController
from controllers.registry import ControllerContext, make, registry
from scenarios.loader import Scenario, load
from twin.evaluation.metrics import DEFAULT_TRANSIENT_S, attenuation_db, compute_metrics
from twin.plant.model import ModelConfig, MountParams
from controllers.core.overrides import OverrideError, apply_overrides
from twin.loop.twin import Twin, TwinConfig
from twin.oracle import OracleTruth  # registers the 'oracle' controller
from twin.drives.stepper import ramp_limits
from twin.outputs.timeseries import write_timeseries_csv
from twin.faults.inject import as_faults, with_base_faults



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

    def write(self, out_dir: str | Path, rrd: bool | str | Path = True, plots: bool = True, spawn: bool = False) -> dict[str, Path]:
        """metrics.json, timeseries.csv, PNG plots and (by default) recording.rrd into out_dir.

        Atomic per run: everything is written into a hidden temporary folder beside the files and renamed into place
        at the end, so an interrupted write (Ctrl-C, an error) leaves none of this run's files, whole or half."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".ptz-twin-write-", dir=out))
        custom_rrd = None if (rrd is True or not rrd) else Path(rrd)
        try:
            written = self._write_files(tmp, rrd, plots, spawn, custom_rrd)
            paths = {}
            for key, p in written.items():
                final = custom_rrd if (key == "recording" and custom_rrd is not None) else out / p.name
                final.parent.mkdir(parents=True, exist_ok=True)
                os.replace(p, final)
                paths[key] = final
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return paths

    def _write_files(self, out: Path, rrd, plots: bool, spawn: bool, custom_rrd: Path | None) -> dict[str, Path]:
        paths = {"metrics": out / "metrics.json", "timeseries": out / "timeseries.csv"}
        paths["metrics"].write_text(json.dumps(self.metrics, indent=2, allow_nan=False) + "\n")
        write_timeseries_csv(paths["timeseries"], self.ticks, self.diagnostics)
        if plots:
            from twin.outputs.plots import write_plots
            for p in write_plots(self.ticks, self.fine, self.imu, self.meta, out):
                paths[p.stem] = p
        if rrd or spawn:
            from twin.outputs.recording import write_recording
            target = out / (custom_rrd.name if custom_rrd is not None else "recording.rrd")
            paths["recording"] = write_recording(target, self.ticks, self.fine, self.imu, self.meta, spawn=spawn,
                                                 camera_frames=self.camera_frames)
        return paths


def _split_overrides(overrides: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    twin_o = {k: v for k, v in overrides.items() if not k.startswith("controller.")}
    ctrl_o = {k[len("controller."):]: v for k, v in overrides.items() if k.startswith("controller.")}
    return twin_o, ctrl_o


def twin_config(s: Scenario, overrides: dict[str, Any]) -> TwinConfig:
    cfg = TwinConfig(model=ModelConfig(mount=MountParams(lever_arm_frd_m=s.lever_arm_frd_m)),
                     initial_pan_rad=s.initial_pan_rad, initial_tilt_rad=s.initial_tilt_rad)
    return apply_overrides(cfg, overrides)


def make_controller(name: str, s: Scenario, overrides: dict[str, Any], desired_fn: Callable | None,
                    period_s: float = 0.05, truth: Any = None, drive=None):
    """A registered controller configured for scenario s (overrides apply to its config dataclass). ``truth``
    (twin/oracle.py OracleTruth) is handed to the factories; only the oracle reads it."""
    ctx = ControllerContext(desired_euler_rad=tuple(s.desired_euler_rad), desired_fn=desired_fn,
                            reference_fn=s.experiment.reference if s.experiment is not None else None,
                            period_s=period_s, scenario=s.name, truth=truth,
                            drive_limits=None if drive is None else {a: ramp_limits(getattr(drive, a)) for a in ("pan", "tilt")},
                            command_latency_s=0.008 if drive is None else drive.command_latency_s)
    return make(name, ctx, overrides)


def _truth_desired_fn(s: Scenario, twin: Twin) -> Callable[[float], tuple[float, float, float]]:
    """Desired camera attitude in NED for the LOS truth. Yaw is relative to the camera's heading at start-up,
    exactly as the thesis' estimator defines it (eq. 4.29 starts at 0)."""
    if s.experiment is not None:
        exp = s.experiment
        return lambda t: exp.desired_euler(t)
    import mujoco
    from twin.plant import frames
    mujoco.mj_kinematics(twin.m, twin.d)
    yaw0 = float(frames.euler_from_R_ned_from_frd(twin.body_R_ned_from_frd("tilt"))[2])
    r, p, y = s.desired_euler_rad
    return lambda t: (r, p, y + yaw0)


def run(scenario: Scenario | str | Path, controller: str | Any | None = None, *, duration_s: float | None = None,
        seed: int | None = None, overrides: dict[str, Any] | None = None, baseline: bool = True,
        progress: Callable[[int, int], None] | None = None, camera_fps: float = 0.0,
        faults: Any = None) -> RunResult:
    """Run a scenario; ``camera_fps`` > 0 also renders the camera's view for the recording (slower). ``faults``
    (twin/faults/: Fault objects or [[faults]] tables) are injected on top of the scenario's own."""
    s = scenario if isinstance(scenario, Scenario) else load(scenario)
    s = replace(s, duration_s=duration_s if duration_s is not None else s.duration_s,
                seed=seed if seed is not None else s.seed, overrides={**s.overrides, **(overrides or {})})
    if not (math.isfinite(s.duration_s) and s.duration_s > 0):
        raise OverrideError(f"duration_s = {s.duration_s!r} is not allowed; expected a finite number > 0")
    twin_o, ctrl_o = _split_overrides(s.overrides)
    cfg = twin_config(s, twin_o)
    fault_list = as_faults(s.faults, f"{s.name}: [[faults]]") + as_faults(faults or (), "faults")
    base = with_base_faults(s.make_base(), fault_list)
    twin = Twin(cfg, base, seed=s.seed, faults=fault_list)
    desired = _truth_desired_fn(s, twin)
    name = controller if isinstance(controller, str) else (getattr(controller, "name", type(controller).__name__)
                                                           if controller is not None else s.controller)
    if controller is None or isinstance(controller, str):
        ctrl = make_controller(name, s, ctrl_o, s.experiment.desired_euler if s.experiment else None,
                               period_s=cfg.model.loop.controller_dt_s, truth=OracleTruth(twin, base, desired),
                               drive=cfg.model.drive)
    elif ctrl_o:
        raise OverrideError(f"controller.* overrides ({', '.join(sorted(ctrl_o))}) apply to registered controllers "
                            f"only; configure your {type(controller).__name__} object directly")
    else:
        ctrl = controller
    meta = {"scenario": s.name, "seed": s.seed, "duration_s": s.duration_s, "controller": name,
            "experiment": s.experiment.meta() if s.experiment else None, "base": base.describe(),
            "faults": [f.describe() for f in fault_list]}
    t0 = time.perf_counter()
    rec = twin.run(ctrl, s.duration_s, desired_fn=desired, progress=progress, camera_fps=camera_fps)
    wall = time.perf_counter() - t0
    # The controller's yaw is relative to its start-up heading (eq. 4.29 starts at 0): add the true start-up
    # heading so that estimate and truth compare in one frame.
    rec.ticks["est_euler_rad"][:, 2] += desired(0.0)[2] - s.desired_euler_rad[2] if s.experiment is None else 0.0
    metrics = {"scenario": s.name, "seed": s.seed, "duration_s": s.duration_s, "controller": name,
               "wall_s": wall, "realtime_factor": s.duration_s / wall if wall > 0 else None,
               "placement": rec.placement}
    transient = s.settle_s + min(DEFAULT_TRANSIENT_S, s.duration_s / 4)
    metrics.update(compute_metrics(rec.ticks, rec.fine, meta, transient_s=transient))
    metrics["attenuation_db"] = None
    if baseline and name != "hold" and s.base.get("kind", "still") != "still" and s.experiment is None:
        hold = Twin(cfg, base, seed=s.seed)
        hrec = hold.run(HoldController(cfg.model.loop.controller_dt_s), s.duration_s, desired_fn=_truth_desired_fn(s, hold))
        hm = compute_metrics(hrec.ticks, hrec.fine, meta, transient_s=transient)
        metrics["los_error_hold_deg"] = hm["los_error_deg"]
        if hm["los_error_deg"] and metrics["los_error_deg"]:
            metrics["attenuation_db"] = attenuation_db(hm["los_error_deg"]["rms"], metrics["los_error_deg"]["rms"])
    return RunResult(s, name, metrics, rec.ticks, rec.fine, rec.imu, rec.diagnostics, meta, rec.camera_frames)
