"""Everything the CLI does, as one Python call::

    import twin.run
    result = twin.run.run("boat", controller="thesis", duration_s=20, seed=1)
    result.metrics["los_error_deg"]["rms"]; result.ticks["pan_encoder_rad"]
    result.write("runs/boat-demo", rrd=True)

``controller`` is a registered name (:func:`controllers`, controllers/registry.py) or any object with the ``controllers.core.interface.Controller``
method ``step(imu, encoders, t_s) -> Command``.

Power-on calibration: a controller with a ``power_on_still_s`` > 0 (the predictive stack's self-calibration,
controllers/calibration/) gets a still base for that long *before* the scenario: the base's motion is shifted by it
(:class:`StillFirst`; the scenario's ``[calibration] still_s`` overrides the length, 0 = none: the controller then
calibrates on whatever the base does), the run lasts that much longer (``metrics["duration_s"]`` stays the
scenario's; the ticks' time starts at power-on) and the statistics window starts after it (and after the
calibration's own duration when that is longer).
``metrics["calibration"]`` holds the controller's ``calibration_report()`` and ``still_s``.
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
from typing import Any, Callable, Mapping

import numpy as np

from controllers.core.interface import HoldController
from controllers.registry import ControllerContext, make, registry
from scenarios.loader import Scenario, load
from scenarios.motion.base import BaseMotion, BaseTrajectory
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
    # The hold baseline (same seed) when a video was asked for: its truth table and its rendered frames.
    hold_fine: dict[str, np.ndarray] | None = None
    hold_camera_frames: tuple[np.ndarray, np.ndarray] | None = None
    # Electronic image stabilization per video frame (contract in docs/video.md): eis_frame_t_s (N,),
    # eis_shift_tele_px / eis_shift_wide_px (N, 2) sensor px (+x right, +y down), eis_roll_rad (N,) (+ = CCW).
    eis: dict[str, np.ndarray] | None = None
    video: bool = False

    def write(self, out_dir: str | Path, rrd: bool | str | Path = True, plots: bool = True, spawn: bool = False) -> dict[str, Path]:
        """metrics.json, timeseries.csv, PNG plots, video.mp4 (runs with ``video=True``) and (by default)
        recording.rrd into out_dir.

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
        if self.video and self.camera_frames is not None:
            from twin.outputs.video import write_video
            paths["video"] = write_video(out / "video.mp4", self)
        if rrd or spawn:
            from twin.outputs.recording import write_recording
            target = out / (custom_rrd.name if custom_rrd is not None else "recording.rrd")
            paths["recording"] = write_recording(target, self.ticks, self.fine, self.imu, self.meta, spawn=spawn,
                                                 camera_frames=None if "video" in paths else self.camera_frames,
                                                 video=paths.get("video"),
                                                 video_t_s=None if "video" not in paths else self.camera_frames[0])
        return paths


def eis_settings(s: Scenario, eis: Any, overrides: dict[str, Any]):
    """The EIS of this run (controllers/eis/eis.py EisSettings), or None: ``eis`` True / an EisSettings / a dict of
    its fields turns it on, False off, None follows the scenario's [eis] table; ``eis.*`` overrides apply to it.
    Its target is the scenario's desired attitude (what the MCPU is told)."""
    from controllers.eis import EisSettings
    table = dict(s.eis or {})
    enabled = table.pop("enabled", bool(table))
    on = bool(enabled) if eis is None else eis is not False
    if not on:
        if overrides:
            raise OverrideError(f"eis.* overrides ({', '.join(sorted(overrides))}) need the EIS on (--eis or "
                                "[eis] enabled = true)")
        return None
    if isinstance(eis, EisSettings):
        base = eis
    else:
        r, p, y = s.desired_euler_rad
        base = EisSettings(**{**table, **(eis if isinstance(eis, dict) else {})}, desired_roll_rad=r,
                           desired_pitch_rad=p, desired_yaw_rad=y)
    return apply_overrides(base, overrides)


def _split_overrides(overrides: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    twin_o = {k: v for k, v in overrides.items() if not k.startswith(("controller.", "eis."))}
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


class StillFirst(BaseTrajectory):
    """``inner`` delayed by ``still_s``: at rest in inner's pose at t = 0 until ``still_s``, then inner's motion
    from its start (the built-in bases all start at rest: a still start, a fade-in, a robot arm's dwell)."""

    def __init__(self, inner: BaseTrajectory, still_s: float):
        self.inner, self.still_s = inner, float(still_s)
        self.name = inner.name

    @property
    def settle_s(self) -> float:
        return self.still_s + float(getattr(self.inner, "settle_s", 0.0))

    @property
    def duration_s(self) -> float | None:
        d = self.inner.duration_s
        return None if d is None else d + self.still_s

    def describe(self) -> dict[str, Any]:
        return {**self.inner.describe(), "power_on_still_s": self.still_s}

    def mean_motion(self, t_s) -> BaseMotion:
        return self.inner.mean_motion(np.asarray(t_s, dtype=float) - self.still_s)

    def sample(self, t_s) -> BaseMotion:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        m = self.inner.sample(np.maximum(t - self.still_s, 0.0))
        before = (t < self.still_s)[:, None]
        z = np.zeros_like(m.vel_ned_m_s)
        return BaseMotion(t, m.pos_ned_m, np.where(before, z, m.vel_ned_m_s), np.where(before, z, m.acc_ned_m_s2),
                          m.euler_rad, np.where(before, z, m.euler_rate_rad_s),
                          np.where(before, z, m.euler_acc_rad_s2))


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


def resolve_scenario(scenario: Scenario | str | Path, *, duration_s: float | None = None, seed: int | None = None,
                     overrides: dict[str, Any] | None = None) -> Scenario:
    """The scenario (a built-in name, a .toml path or a Scenario) with the run's duration, seed and overrides."""
    s = scenario if isinstance(scenario, Scenario) else load(scenario)
    s = replace(s, duration_s=duration_s if duration_s is not None else s.duration_s,
                seed=seed if seed is not None else s.seed, overrides={**s.overrides, **(overrides or {})})
    if not (math.isfinite(s.duration_s) and s.duration_s > 0):
        raise OverrideError(f"duration_s = {s.duration_s!r} is not allowed; expected a finite number > 0")
    return s


@dataclass(frozen=True)
class TwinSetup:
    """What :func:`run` builds from a scenario before it runs it (also what the Gymnasium env wraps, twin/gym)."""

    scenario: Scenario
    config: TwinConfig
    base: Any
    twin: Twin
    desired_fn: Callable[[float], tuple[float, float, float]]
    controller_overrides: dict[str, Any]
    faults: tuple = ()


def setup_twin(s: Scenario, faults: Any = None) -> TwinSetup:
    """The twin of scenario s at its power-on state for s.seed, its base trajectory and the desired attitude of the
    LOS truth; the ``controller.*`` overrides are returned for the controller. ``faults`` (twin/faults/: Fault
    objects or [[faults]] tables) are injected on top of the scenario's own."""
    twin_o, ctrl_o = _split_overrides(s.overrides)
    cfg = twin_config(s, twin_o)
    fault_list = as_faults(s.faults, f"{s.name}: [[faults]]") + as_faults(faults or (), "faults")
    base = with_base_faults(s.make_base(), fault_list)
    twin = Twin(cfg, base, seed=s.seed, faults=fault_list)
    desired = _truth_desired_fn(s, twin)
    return TwinSetup(s, cfg, base, twin, desired, ctrl_o, tuple(fault_list))


def _needs_baseline(s: Scenario, controller_name: str) -> bool:
    return controller_name != "hold" and s.base.get("kind", "still") != "still" and s.experiment is None


def _hold_los(s: Scenario, cfg: TwinConfig, base: Any, meta: dict[str, Any], transient_s: float) -> dict | None:
    """``los_error_deg`` of the camera held still (motors at rest) on the same base motion, seed and twin."""
    hold = Twin(cfg, base, seed=s.seed)
    hrec = hold.run(HoldController(cfg.model.loop.controller_dt_s), s.duration_s, desired_fn=_truth_desired_fn(s, hold))
    return compute_metrics(hrec.ticks, hrec.fine, meta, transient_s=transient_s)["los_error_deg"]


def hold_baseline(scenario: Scenario | str | Path, *, duration_s: float | None = None, seed: int | None = None,
                  overrides: dict[str, Any] | None = None) -> dict | None:
    """The hold baseline of :func:`run`'s ``attenuation_db`` (its ``los_error_hold_deg``), computed alone so that
    a batch computes it once per (scenario, seed, duration, twin overrides) and hands it to every run there as
    ``run(..., baseline=that)``. It does not depend on the controller: ``controller.*`` overrides are ignored.
    None where :func:`run` computes no baseline (a still base, an experiment)."""
    s = resolve_scenario(scenario, duration_s=duration_s, seed=seed, overrides=overrides)
    if not _needs_baseline(s, ""):
        return None
    twin_o, _ = _split_overrides(s.overrides)
    cfg = twin_config(s, twin_o)
    meta = {"scenario": s.name, "seed": s.seed, "duration_s": s.duration_s, "experiment": None}
    return _hold_los(s, cfg, s.make_base(), meta, s.settle_s + min(DEFAULT_TRANSIENT_S, s.duration_s / 4))


def run(scenario: Scenario | str | Path, controller: str | Any | None = None, *, duration_s: float | None = None,
        seed: int | None = None, overrides: dict[str, Any] | None = None, baseline: bool | Mapping[str, Any] = True,
        progress: Callable[[int, int], None] | None = None, camera_fps: float = 0.0,
        camera_size: tuple[int, int] | None = None, video: bool = False, eis: Any = None,
        faults: Any = None) -> RunResult:
    """Run a scenario; ``camera_fps`` > 0 also renders the camera's tele and wide view (``camera_size`` W x H px,
    default 320 x 240) for the recording (slower). ``video=True`` renders at the video rate and size
    (twin/outputs/video.py: 30 fps, 480 x 270 unless given) for this run *and* the hold baseline (same seed), so
    that ``write`` can compose the side-by-side video.mp4. ``eis``: the MCPU's electronic image stabilization
    (:func:`eis_settings`; None: the scenario's [eis] table). ``faults`` (twin/faults/: Fault objects or [[faults]]
    tables) are injected on top of the scenario's own.

    ``baseline``: True simulates the hold baseline for ``attenuation_db``; False skips it; a mapping is a baseline
    computed before by :func:`hold_baseline` for the same scenario, seed, duration and twin overrides (the caller
    keys it so), used as is."""
    s = resolve_scenario(scenario, duration_s=duration_s, seed=seed, overrides=overrides)
    eis_cfg = eis_settings(s, eis, {k[len("eis."):]: v for k, v in s.overrides.items() if k.startswith("eis.")})
    ts = setup_twin(s, faults)
    cfg, base, twin, desired, ctrl_o = ts.config, ts.base, ts.twin, ts.desired_fn, ts.controller_overrides
    fault_list = list(ts.faults)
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
    need_s = float(getattr(ctrl, "power_on_still_s", 0.0) or 0.0)
    pre_s = need_s if s.calibration_still_s is None else s.calibration_still_s
    if need_s > 0.0 and pre_s > 0.0 and s.experiment is None:      # the still phase before the scenario
        base = StillFirst(base, pre_s)
        fault_list = [replace(f, start_s=f.start_s + pre_s) for f in fault_list]   # on the scenario's clock
        twin = Twin(cfg, base, seed=s.seed, faults=fault_list)
        desired = _truth_desired_fn(s, twin)
        if controller is None or isinstance(controller, str):
            ctrl = make_controller(name, s, ctrl_o, None, period_s=cfg.model.loop.controller_dt_s,
                                   truth=OracleTruth(twin, base, desired), drive=cfg.model.drive)
    else:
        pre_s = 0.0
    meta = {"scenario": s.name, "seed": s.seed, "duration_s": s.duration_s, "power_on_still_s": pre_s,
            "controller": name, "experiment": s.experiment.meta() if s.experiment else None, "base": base.describe(),
            "faults": [f.describe() for f in fault_list]}
    if video:
        from twin.outputs.video import PANEL_SIZE_PX, VIDEO_FPS
        if camera_fps and camera_fps != VIDEO_FPS:
            raise OverrideError(f"camera_fps = {camera_fps!r} with video=True is not allowed; expected 0 or "
                                f"{VIDEO_FPS:g} (the video and its metric run at {VIDEO_FPS:g} fps)")
        camera_fps = VIDEO_FPS
        camera_size = camera_size or PANEL_SIZE_PX
    cam_kw = {"camera_fps": camera_fps} if camera_size is None else {"camera_fps": camera_fps, "camera_size": tuple(camera_size)}
    t0 = time.perf_counter()
    # the EIS's own filter powers on for the last 2.5 s of a power-on sweep (its final still dwell, >= 3 s)
    rec = twin.run(ctrl, s.duration_s + pre_s, desired_fn=desired, progress=progress, eis=eis_cfg,
                   eis_start_s=max(0.0, pre_s - 2.5), **cam_kw)
    wall = time.perf_counter() - t0
    # The controller's yaw is relative to its start-up heading (eq. 4.29 starts at 0): add the true start-up
    # heading so that estimate and truth compare in one frame.
    rec.ticks["est_euler_rad"][:, 2] += desired(0.0)[2] - s.desired_euler_rad[2] if s.experiment is None else 0.0
    metrics = {"scenario": s.name, "seed": s.seed, "duration_s": s.duration_s, "controller": name,
               "wall_s": wall, "realtime_factor": (s.duration_s + pre_s) / wall if wall > 0 else None,
               "placement": rec.placement}
    # the window starts after the calibration too when it runs inside the scenario ([calibration] still_s < need)
    transient = max(pre_s + s.settle_s, need_s) + min(DEFAULT_TRANSIENT_S, s.duration_s / 4)
    metrics.update(compute_metrics(rec.ticks, rec.fine, meta, transient_s=transient))
    if eis_cfg is not None:
        from twin.evaluation.eis_metrics import compute_eis_metrics
        metrics["eis"] = {"fps": eis_cfg.fps, "margin_fraction": eis_cfg.margin_fraction,
                          "exposure_s": eis_cfg.exposure_s, "rotate_crop": eis_cfg.rotate_crop,
                          "centering_tau_s": eis_cfg.centering_tau_s,
                          "mid_ranging": bool(getattr(ctrl, "mid_ranging", False))}
        metrics.update(compute_eis_metrics(rec.eis, rec.fine, exposure_s=eis_cfg.exposure_s,
                                           width_px=eis_cfg.width_px, hfov_wide_rad=eis_cfg.hfov_wide_rad,
                                           hfov_tele_rad=eis_cfg.hfov_tele_rad, transient_s=transient))
    if need_s > 0.0 or callable(getattr(ctrl, "calibration_report", None)):
        report = ctrl.calibration_report() if callable(getattr(ctrl, "calibration_report", None)) else None
        metrics["calibration"] = {**(report or {}), "still_s": pre_s}
    metrics["attenuation_db"] = None
    hrec = rec if video and name == "hold" else None
    want_hold = (isinstance(baseline, Mapping) or bool(baseline)) and _needs_baseline(s, name)
    given = dict(baseline) if isinstance(baseline, Mapping) else None
    if (want_hold and given is None) or (video and hrec is None):
        hold = Twin(cfg, base, seed=s.seed)
        hrec = hold.run(HoldController(cfg.model.loop.controller_dt_s), s.duration_s + pre_s,
                        desired_fn=_truth_desired_fn(s, hold),
                        **(cam_kw if video else {}))
    if want_hold:
        hold_los = given if given is not None else compute_metrics(hrec.ticks, hrec.fine, meta,
                                                                   transient_s=transient)["los_error_deg"]
        metrics["los_error_hold_deg"] = hold_los
        if hold_los and metrics["los_error_deg"]:
            metrics["attenuation_db"] = attenuation_db(hold_los["rms"], metrics["los_error_deg"]["rms"])
    result = RunResult(s, name, metrics, rec.ticks, rec.fine, rec.imu, rec.diagnostics, meta, rec.camera_frames,
                       eis=rec.eis)
    if video:
        result.video, result.hold_fine, result.hold_camera_frames = True, hrec.fine, hrec.camera_frames
    return result
