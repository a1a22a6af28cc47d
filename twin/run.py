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

Power-on calibration: a controller with a ``power_on_still_s`` > 0 (the predictive stack's self-calibration,
controllers/calibration/) gets a still base for that long *before* the scenario: the base's motion is shifted by it
(:class:`StillFirst`; the scenario's ``[calibration] still_s`` overrides the length, 0 = none: the controller then
calibrates on whatever the base does), the run lasts that much longer (``metrics["duration_s"]`` stays the
scenario's; the ticks' time starts at power-on) and the statistics window starts after it (and after the
calibration's own duration when that is longer).
``metrics["calibration"]`` holds the controller's ``calibration_report()`` and ``still_s``.
"""
from __future__ import annotations

import functools
import json
import math
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from controllers.core.interface import HoldController
from controllers.registry import ControllerContext, make, registry
from controllers.core.units import DEG
from controllers.pointing.axis import pan_tilt_from_axis
from scenarios.loader import Scenario, ScenarioError, dump, load
from scenarios.motion.base import BaseMotion, BaseTrajectory
from twin.evaluation.metrics import DEFAULT_TRANSIENT_S, attenuation_db, compute_metrics, desired_out_of_reach
from twin.plant import frames
from twin.plant.model import ModelConfig, MountParams
from controllers.core.overrides import OverrideError, apply_overrides
from twin.loop.twin import Twin, TwinConfig
from twin.oracle import OracleTruth  # registers the 'oracle' controller
from twin.drives.stepper import ramp_limits
from twin.outputs.timeseries import write_timeseries_csv
from twin.loop.recorder import STREAM_ABOVE_S, STREAM_SEGMENT_S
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
    #: the held-still baseline's 200 Hz truth (same columns as ``fine``), None when no baseline ran
    baseline_fine: dict[str, np.ndarray] | None = None
    #: a streamed run (``meta["stream"]``): the files written during the run ("timeseries", "recording"), which
    #: ``write`` links (or copies) into place; ``ticks``/``fine``/``imu`` are then decimated tables
    spooled: dict[str, Path] | None = None

    def resolved_scenario(self) -> dict[str, Any]:
        """The scenario exactly as run, as the TOML table ``scenario.resolved.toml`` holds (scenarios/loader.py
        ``dump``) with its ``[provenance]``."""
        prov = {k: v for k, v in self.metrics.get("provenance", {}).items()
                if v is not None and k not in ("base", "overrides")}      # those two are the file's own tables
        return dump(replace(self.scenario, controller=self.controller), provenance=prov)

    def write(self, out_dir: str | Path, rrd: bool | str | Path = True, plots: bool = True, spawn: bool = False,
              progress: Callable[[str], None] | None = None) -> dict[str, Path]:
        """metrics.json, scenario.resolved.toml, timeseries.csv, PNG plots, video.mp4 (runs with ``video=True``) and (by default)
        recording.rrd into out_dir.

        Atomic per run: everything is written into a hidden temporary folder beside the files and renamed into place
        at the end, so an interrupted write (Ctrl-C, an error) leaves none of this run's files, whole or half.
        ``progress(what)`` is called before each of them ("metrics", "plots", "recording", ...)."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".ptz-twin-write-", dir=out))
        custom_rrd = None if (rrd is True or not rrd) else Path(rrd)
        try:
            written = self._write_files(tmp, rrd, plots, spawn, custom_rrd, progress or (lambda what: None))
            paths = {}
            for key, p in written.items():
                final = custom_rrd if (key == "recording" and custom_rrd is not None) else out / p.name
                final.parent.mkdir(parents=True, exist_ok=True)
                os.replace(p, final)
                paths[key] = final
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return paths

    def _write_files(self, out: Path, rrd, plots: bool, spawn: bool, custom_rrd: Path | None, say) -> dict[str, Path]:
        import tomli_w
        paths = {"metrics": out / "metrics.json", "scenario": out / RESOLVED_NAME, "timeseries": out / "timeseries.csv"}
        say("metrics")
        paths["metrics"].write_text(json.dumps(self.metrics, indent=2, allow_nan=False) + "\n")
        paths["scenario"].write_text(_RESOLVED_HEADER + tomli_w.dumps(self.resolved_scenario()))
        say("timeseries")
        if self.spooled is not None:
            _place_spooled(self.spooled["timeseries"], paths["timeseries"])
        else:
            write_timeseries_csv(paths["timeseries"], self.ticks, self.diagnostics)
        if plots:
            say("plots")
            from twin.outputs.plots import write_plots
            for p in write_plots(self.ticks, self.fine, self.imu, self.meta, out, baseline_fine=self.baseline_fine):
                paths[p.stem] = p
        if self.video and self.camera_frames is not None:
            from twin.outputs.video import write_video
            paths["video"] = write_video(out / "video.mp4", self)
        if (rrd or spawn) and self.spooled is not None:
            say("recording")
            paths["recording"] = _spooled_recording(self.spooled, out / (custom_rrd.name if custom_rrd is not None
                                                                         else "recording.rrd"), spawn)
        elif rrd or spawn:
            say("recording")
            from twin.outputs.recording import write_recording
            target = out / (custom_rrd.name if custom_rrd is not None else "recording.rrd")
            paths["recording"] = write_recording(target, self.ticks, self.fine, self.imu, self.meta, spawn=spawn,
                                                 camera_frames=None if "video" in paths else self.camera_frames,
                                                 video=paths.get("video"),
                                                 video_t_s=None if "video" not in paths else self.camera_frames[0])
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


def eis_settings(s: Scenario, eis: Any, overrides: dict[str, Any],
                 desired_euler_rad: tuple[float, float, float] | None = None):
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
        r, p, y = s.desired_euler_rad if desired_euler_rad is None else desired_euler_rad
        base = EisSettings(**{**table, **(eis if isinstance(eis, dict) else {})}, desired_roll_rad=r,
                           desired_pitch_rad=p, desired_yaw_rad=y)
    return apply_overrides(base, overrides)


def _split_overrides(overrides: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    twin_o = {k: v for k, v in overrides.items() if not k.startswith(("controller.", "eis."))}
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
    try:
        return make(name, ctx, overrides)
    except OverrideError as e:                 # the key as the user typed it: controller.<key>
        msg = str(e)
        for k in sorted(overrides, key=len, reverse=True):
            if repr(k) in msg:
                msg = msg.replace(repr(k), repr(f"controller.{k}"), 1)
                break
        raise OverrideError(msg) from None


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


def _set_faults(faults: tuple, replace_with: Any, append: Any) -> tuple:
    """``--set faults=[{kind = "encoder_spike", start_s = 12}, ...]`` replaces the scenario's ``[[faults]]``;
    ``--set 'faults+={kind = "imu_stuck", start_s = 5}'`` (one table or a list of them) adds to them. The tables
    are those of ``[[faults]]`` (user units, twin/faults/catalogue.py); errors name the key and the kinds."""
    from twin.faults.catalogue import fault_kinds
    out = tuple(faults)
    for key, v in (("faults", replace_with), ("faults+", append)):
        if v is None:
            continue
        if isinstance(v, dict):
            v = [v]
        if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
            raise OverrideError(f"--set {key} = {v!r} is not allowed; expected a TOML inline table or a list of "
                                f"them, e.g. {key}=[{{kind = \"encoder_spike\", start_s = 12}}]; kinds: "
                                f"{', '.join(fault_kinds())}")
        new = as_faults(v, f"--set {key}")
        out = new if key == "faults" else out + new
    return out


def resolve_scenario(scenario: Scenario | str | Path, *, duration_s: float | None = None, seed: int | None = None,
                     overrides: dict[str, Any] | None = None) -> Scenario:
    """The scenario (a built-in name, a .toml path or a Scenario) with the run's duration, seed and overrides."""
    s = scenario if isinstance(scenario, Scenario) else load(scenario)
    overrides = dict(overrides or {})
    inner = sorted(k for k in overrides if k.startswith(("faults.", "faults+.")))
    if inner:
        raise OverrideError(f"--set {inner[0]}: faults is a list, set whole: --set 'faults=[{{kind = \"...\", "
                            "start_s = ...}]' replaces the scenario's, --set 'faults+={kind = ...}' appends one")
    faults = _set_faults(s.faults, overrides.pop("faults", None), overrides.pop("faults+", None))
    s = replace(s, duration_s=duration_s if duration_s is not None else s.duration_s,
                seed=seed if seed is not None else s.seed, overrides={**s.overrides, **overrides}, faults=faults)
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
    desired = _truth_desired_fn(s, base)
    return TwinSetup(s, cfg, base, twin, desired, ctrl_o, tuple(fault_list))


def _needs_baseline(s: Scenario, controller_name: str) -> bool:
    return controller_name != "hold" and s.base.get("kind", "still") != "still" and s.experiment is None


def _hold_figures(s: Scenario, cfg: TwinConfig, base: Any, meta: dict[str, Any], transient_s: float) -> dict:
    """The camera held still (motors at rest) on the same base motion, seed and twin, pointed along the desired axis
    at t = 0: its ``los_error_deg`` statistics (rms, p95, max; none when the statistics window is empty) with
    ``jitter`` (its ``los_jitter_deg``) and ``start_pan_tilt_deg`` (the held pan and tilt [deg])."""
    desired = _truth_desired_fn(s, base)
    pan0, tilt0 = pointing_at_desired(Twin(cfg, base, seed=s.seed), desired(0.0))
    hold = Twin(replace(cfg, initial_pan_rad=pan0, initial_tilt_rad=tilt0), base, seed=s.seed)
    st = _streamed(s.duration_s, None, meta, transient_s)
    hrec = hold.run(HoldController(cfg.model.loop.controller_dt_s), s.duration_s, desired_fn=desired,
                    **_stream_kw(st, cfg))
    hm = _metrics_of(hrec, st, meta, transient_s)
    return {**(hm["los_error_deg"] or {}), "jitter": hm["los_jitter_deg"], "start_pan_tilt_deg": [pan0 / DEG, tilt0 / DEG]}


def scenario_twin_config(s: Scenario) -> TwinConfig:
    """The TwinConfig a run of the resolved scenario ``s`` builds (its twin overrides applied; controller.* ignored)."""
    twin_o, _ = _split_overrides(s.overrides)
    return twin_config(s, twin_o)


def hold_baseline(scenario: Scenario | str | Path, *, duration_s: float | None = None, seed: int | None = None,
                  overrides: dict[str, Any] | None = None) -> dict | None:
    """The hold baseline of :func:`run`'s ``attenuation_db`` and ``attenuation_jitter_db``, computed alone so that a
    batch computes it once per (scenario, seed, duration, twin overrides) and hands it to every run there as
    ``run(..., baseline=that)``: the held camera's LOS error statistics (``rms``, ``p95``, ``max``: the run's
    ``los_error_hold_deg``) with ``jitter`` (its ``los_jitter_hold_deg``) and ``start_pan_tilt_deg``. It does not
    depend on the controller: ``controller.*`` overrides are ignored. None where :func:`run` computes no baseline
    (a still base, an experiment)."""
    s = resolve_scenario(scenario, duration_s=duration_s, seed=seed, overrides=overrides)
    if not _needs_baseline(s, ""):
        return None
    cfg = scenario_twin_config(s)
    meta = {"scenario": s.name, "seed": s.seed, "duration_s": s.duration_s, "experiment": None}
    base = with_base_faults(s.make_base(), as_faults(s.faults, f"{s.name}: [[faults]]"))   # as run()'s own hold
    return _hold_figures(s, cfg, base, meta, s.settle_s + min(DEFAULT_TRANSIENT_S, s.duration_s / 4))


def run(scenario: Scenario | str | Path, controller: str | Any | None = None, *, duration_s: float | None = None,
        seed: int | None = None, overrides: dict[str, Any] | None = None, baseline: bool | Mapping[str, Any] = True,
        progress: Callable[[int, int], None] | None = None, camera_fps: float = 0.0,
        camera_size: tuple[int, int] | None = None, video: bool = False, eis: Any = None,
        faults: Any = None, stage: Callable[[str], None] | None = None, segment_s: float | None = None,
        record: bool = True) -> RunResult:
    """Run a scenario; ``camera_fps`` > 0 also renders the camera's tele and wide view (``camera_size`` W x H px,
    default 320 x 240) for the recording (slower). ``video=True`` renders at the video rate and size
    (twin/outputs/video.py: 30 fps, 480 x 270 unless given) for this run *and* the hold baseline (same seed), so
    that ``write`` can compose the side-by-side video.mp4. ``eis``: the MCPU's electronic image stabilization
    (:func:`eis_settings`; None: the scenario's [eis] table). ``faults`` (twin/faults/: Fault objects or [[faults]]
    tables) are injected on top of the scenario's own.

    ``progress(i, n)`` counts the controller ticks of the stabilized run and then of the held-still baseline (n is
    their sum); ``stage(what)`` is called as each starts ("stabilized run", "hold baseline").

    ``baseline``: True simulates the hold baseline for ``attenuation_db``; False skips it; a mapping is a baseline
    computed before by :func:`hold_baseline` for the same scenario, seed, duration and twin overrides (the caller
    keys it so), used as is (the same figures as a run that simulates its own).

    ``segment_s``: a run longer than ``STREAM_ABOVE_S`` (600 s, the power-on still included) is processed in segments
    of ``STREAM_SEGMENT_S`` (60 s) with memory that does not grow with its duration (docs/speed.md, "Long runs");
    ``segment_s`` > 0 streams any run in segments that long, 0 never. A streamed run's metrics are the whole-run
    ones (tests/integration/test_streaming.py), its timeseries.csv and (``record``) recording.rrd are written at
    full rate during the run (``RunResult.spooled``), and its ``ticks``/``fine``/``imu`` are decimated
    (``meta["stream"]``). A run with video, rendered frames or the EIS is never streamed."""
    extra = dict(overrides or {})
    s = resolve_scenario(scenario, duration_s=duration_s, seed=seed, overrides=overrides)
    eis_o = {k[len("eis."):]: v for k, v in s.overrides.items() if k.startswith("eis.")}
    eis_settings(s, eis, eis_o)                 # checked before anything runs; built below in the MCPU's frame
    ts = setup_twin(s, faults)
    cfg, base, twin, desired, ctrl_o = ts.config, ts.base, ts.twin, ts.desired_fn, ts.controller_overrides
    fault_list = list(ts.faults)
    name = controller if isinstance(controller, str) else (getattr(controller, "name", type(controller).__name__)
                                                           if controller is not None else s.controller)

    def mcpu_desired(bs) -> tuple[float, float, float]:
        # The controllers' yaw starts at 0 at power-on (eq. 4.29): their desired yaw is the NED one minus the
        # camera's heading as built (the base's yaw at t = 0 plus the initial pan; exact on a level base, and every
        # built-in scenario starts level: then it is yaw_deg - pan_deg); their estimate plus the camera's measured
        # power-on heading is NED. The EIS on the MCPU gets the same.
        yaw_built = float(bs.sample(np.zeros(1)).euler_rad[0, 2]) + cfg.initial_pan_rad
        return (s.desired_euler_rad[0], s.desired_euler_rad[1], _wrap_pi(desired(0.0)[2] - yaw_built))

    def controller_for(tw: Twin, bs) -> Any:
        des_ctrl = mcpu_desired(bs)
        return make_controller(name, s, ctrl_o, s.experiment.desired_euler if s.experiment else None,
                               period_s=cfg.model.loop.controller_dt_s, truth=OracleTruth(tw, bs, desired),
                               drive=cfg.model.drive, desired_euler_rad=des_ctrl)
    if controller is None or isinstance(controller, str):
        ctrl = controller_for(twin, base)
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
        if controller is None or isinstance(controller, str):
            ctrl = controller_for(twin, base)
    else:
        pre_s = 0.0
    yaw_cam0 = _camera_yaw_rad(twin)
    eis_cfg = eis_settings(s, eis, eis_o, desired_euler_rad=mcpu_desired(base))
    g = cfg.model.gimbal
    # the window starts after the calibration too when it runs inside the scenario ([calibration] still_s < need)
    transient = max(pre_s + s.settle_s, need_s) + min(DEFAULT_TRANSIENT_S, s.duration_s / 4)
    if need_s > 0.0 and s.experiment is None:   # the power-on sweep's length, for the plots' band and the summary
        meta_cal = {"calibration_s": need_s}
    else:
        meta_cal = {}
    meta = {"scenario": s.name, "seed": s.seed, "duration_s": s.duration_s, "power_on_still_s": pre_s, **meta_cal,
            "controller": name, "experiment": s.experiment.meta() if s.experiment else None, "base": base.describe(),
            "faults": [f.describe() for f in fault_list], "statistics_from_s": transient,
            "tilt_range_rad": (g.tilt_min_rad, g.tilt_max_rad)}
    if video:
        from twin.outputs.video import PANEL_SIZE_PX, VIDEO_FPS
        if camera_fps and camera_fps != VIDEO_FPS:
            raise OverrideError(f"camera_fps = {camera_fps!r} with video=True is not allowed; expected 0 or "
                                f"{VIDEO_FPS:g} (the video and its metric run at {VIDEO_FPS:g} fps)")
        camera_fps = VIDEO_FPS
        camera_size = camera_size or PANEL_SIZE_PX
    cam_kw = {"camera_fps": camera_fps} if camera_size is None else {"camera_fps": camera_fps, "camera_size": tuple(camera_size)}
    hrec = None
    want_hold = (isinstance(baseline, Mapping) or bool(baseline)) and _needs_baseline(s, name)
    given = dict(baseline) if isinstance(baseline, Mapping) else None
    run_hold = (want_hold and given is None) or (video and name != "hold")
    n_ticks = int(round((s.duration_s + pre_s) / cfg.model.loop.controller_dt_s))
    total = n_ticks * (2 if run_hold else 1)

    def part(offset: int):
        return None if progress is None else (lambda i, n: progress(offset + i, total))
    if run_hold:      # at the base's t = 0 pose, before the run moves it
        pan0, tilt0 = pointing_at_desired(twin, desired(0.0))
    if stage is not None:
        stage("stabilized run")
    t0 = time.perf_counter()
    # the EIS's own filter powers on for the last 2.5 s of a power-on sweep (its final still dwell, >= 3 s)
    st = _streamed(s.duration_s + pre_s, segment_s, meta, transient, video=video or bool(camera_fps),
                   eis=eis_cfg is not None, files=True, record=record,
                   yaw_cam0=yaw_cam0 if s.experiment is None else 0.0,
                   tilt_range=(g.tilt_min_rad, g.tilt_max_rad) if s.experiment is None else None)
    rec = twin.run(ctrl, s.duration_s + pre_s, desired_fn=desired, progress=part(0), eis=eis_cfg,
                   eis_start_s=max(0.0, pre_s - 2.5), **_stream_kw(st, cfg), **cam_kw)
    wall = time.perf_counter() - t0
    if s.experiment is None and st is None:        # a streamed run's segments got it (_StreamedRun)
        rec.ticks["est_euler_rad"][:, 2] += yaw_cam0
    metrics = {"scenario": s.name, "seed": s.seed, "base_seed": s.base.get("seed", s.seed),
               "duration_s": s.duration_s, "controller": name,
               "wall_s": wall, "realtime_factor": (s.duration_s + pre_s) / wall if wall > 0 else None,
               "placement": rec.placement}
    metrics.update(_metrics_of(rec, st, meta, transient))
    warnings: list[str] = []
    if metrics["los_error_deg"] is None:
        warnings.append(f"no statistics: the run ends at {s.duration_s:g} s, before the statistics window opens at "
                        f"{transient - pre_s:g} s ({_settle_text(s)}a {transient - pre_s - s.settle_s:g} s controller "
                        f"start-up); run longer than {transient - pre_s:g} s")
    for f in fault_list:                       # a fault that never fires would read as survived
        if f.start_s >= s.duration_s and not getattr(f, "settled", False):
            warnings.append(f"fault {f.kind} starts at {f.start_s:g} s, at or after the run's end ({s.duration_s:g} s):"
                            " it was never injected")
    if s.experiment is None:
        reach = desired_out_of_reach(rec.fine, g.tilt_min_rad, g.tilt_max_rad) if st is None else st.metrics.reach
        metrics["desired_out_of_reach"] = reach
        if reach["samples"]:
            warnings.append(f"the desired axis left the gimbal's reachable set (tilt [{g.tilt_min_rad / DEG:g}, "
                            f"{g.tilt_max_rad / DEG:g}] deg relative to the base) for {reach['duration_s']:.2f} s of "
                            f"the run, first at t = {reach['first_s'] - pre_s:.2f} s, up to "
                            f"{reach['max_beyond_deg']:.2f} deg beyond: the LOS error there is the gimbal's reach, "
                            "not the stabilizer")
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
    metrics["attenuation_jitter_db"] = None
    if video and name == "hold":
        hrec = rec
    if run_hold:
        if stage is not None:
            stage("hold baseline")
        hold = Twin(replace(cfg, initial_pan_rad=pan0, initial_tilt_rad=tilt0), base, seed=s.seed)
        hst = _streamed(s.duration_s + pre_s, segment_s, meta, transient, video=video)
        hrec = hold.run(HoldController(cfg.model.loop.controller_dt_s), s.duration_s + pre_s, desired_fn=desired,
                        **_stream_kw(hst, cfg),
                        progress=part(n_ticks), **(cam_kw if video else {}))
    baseline_fine = None
    if want_hold:
        if given is not None:            # hold_baseline's figures (an older mapping: the LOS statistics alone)
            hold_jit, hold_start = given.pop("jitter", None), given.pop("start_pan_tilt_deg", None)
            hold_los = given or None
            if hold_jit is not None:
                metrics["los_jitter_hold_deg"] = hold_jit
            if hold_start is not None:
                metrics["hold_start_pan_tilt_deg"] = list(hold_start)
        else:
            hm = _metrics_of(hrec, hst, meta, transient)
            hold_los, hold_jit = hm["los_error_deg"], hm["los_jitter_deg"]
            metrics["los_jitter_hold_deg"] = hold_jit
            metrics["hold_start_pan_tilt_deg"] = [pan0 / DEG, tilt0 / DEG]
            baseline_fine = hrec.fine
        metrics["los_error_hold_deg"] = hold_los
        if hold_los and metrics["los_error_deg"]:
            metrics["attenuation_db"] = attenuation_db(hold_los["rms"], metrics["los_error_deg"]["rms"])
        if hold_jit and metrics["los_jitter_deg"]:
            metrics["attenuation_jitter_db"] = attenuation_db(hold_jit["rms"], metrics["los_jitter_deg"]["rms"])
    metrics["warnings"] = warnings
    metrics["provenance"] = {"package_version": package_version(), "git_commit": git_commit(),
                             "scenario_file": s.source or None, "overrides_set": extra or None,
                             "overrides": s.overrides or None, "base": s.base,
                             "python_controller": None if controller is None or isinstance(controller, str)
                             else f"{type(controller).__module__}.{type(controller).__qualname__}"}
    s = replace(s, faults=tuple(ts.faults))     # the resolved scenario holds every fault, on its own clock
    if st is not None:
        _stream_outcome(st, rec, meta, warnings)
    result = RunResult(s, name, metrics, rec.ticks, rec.fine, rec.imu, rec.diagnostics, meta, rec.camera_frames,
                       eis=rec.eis, baseline_fine=baseline_fine)
    if video:
        result.video, result.hold_fine, result.hold_camera_frames = True, hrec.fine, hrec.camera_frames
    if st is not None:
        result.spooled, result._spool = st.files(), st      # the spool folder lives as long as the result
    return result


# ------------------------------------------------------------------ long runs: the run in segments (issue 12 sec. 4)
# STREAM_ABOVE_S, STREAM_SEGMENT_S: twin/loop/recorder.py (the CLI's memory estimate uses them too)


def stream_segment_s(duration_s: float, segment_s: float | None = None, *, video: bool = False,
                     eis: bool = False) -> float | None:
    """The segment length [s] a run of ``duration_s`` is streamed in, or None (whole-run): ``segment_s`` None =
    automatic (``STREAM_SEGMENT_S`` above ``STREAM_ABOVE_S``, never with video, rendered frames or the EIS), 0 =
    never, > 0 = always (an error with video, frames or the EIS, which keep their frames in memory)."""
    if segment_s is None:
        return STREAM_SEGMENT_S if duration_s > STREAM_ABOVE_S and not (video or eis) else None
    if not (isinstance(segment_s, (int, float)) and math.isfinite(segment_s) and segment_s >= 0):
        raise OverrideError(f"segment_s = {segment_s!r} is not allowed; expected a finite number >= 0 (0: never "
                            "stream)")
    if segment_s == 0:
        return None
    if video or eis:
        raise OverrideError(f"segment_s = {segment_s!r} is not allowed with video, rendered camera frames or the EIS "
                            "(their frames are kept whole); expected 0 or None")
    return float(segment_s)


class _StreamedRun:
    """The sink of a streamed run's segments (twin/loop/recorder.py Streaming): the yaw of the estimate made NED,
    the metrics accumulated (twin/evaluation/streaming.py), timeseries.csv appended and (``record``) the rerun
    recording streamed to its file, all in a spool folder of their own (removed with this object)."""

    def __init__(self, segment_s: float, meta: dict[str, Any], transient_s: float, *, files: bool = False,
                 record: bool = False, yaw_cam0: float = 0.0, tilt_range: tuple[float, float] | None = None):
        import weakref
        from twin.evaluation.streaming import StreamingMetrics
        from twin.outputs.timeseries import TimeseriesCsvWriter
        self.segment_s, self.yaw_cam0, self.segments = segment_s, yaw_cam0, 0
        if files:
            meta["stream"] = {"segment_s": segment_s}            # in the recording's run info too
        self.dir = Path(tempfile.mkdtemp(prefix="ptz-twin-stream-"))
        self._cleanup = weakref.finalize(self, shutil.rmtree, str(self.dir), True)
        self.metrics = StreamingMetrics(meta, transient_s=transient_s, tilt_range_rad=tilt_range, spool_dir=self.dir)
        self.csv = TimeseriesCsvWriter(self.dir / "timeseries.csv") if files else None
        self.rrd = None
        if files and record:
            from twin.outputs.recording import RecordingWriter
            self.rrd = RecordingWriter(self.dir / "recording.rrd", meta)

    def __call__(self, seg) -> None:
        if self.yaw_cam0:
            seg.ticks["est_euler_rad"][:, 2] += self.yaw_cam0
        self.metrics.add(seg.ticks, seg.fine, last=seg.last)
        if self.csv is not None:
            self.csv.append(seg.ticks, seg.diagnostics)
        if self.rrd is not None:
            self.rrd.add(seg.ticks, seg.fine, seg.imu)
        self.segments += 1

    def files(self) -> dict[str, Path]:
        out = {}
        if self.csv is not None:
            out["timeseries"] = self.csv.close()
        if self.rrd is not None:
            out["recording"] = self.rrd.close()
        return out


def _streamed(duration_s: float, segment_s: float | None, meta: dict[str, Any], transient_s: float, *,
              video: bool = False, eis: bool = False, **kw) -> _StreamedRun | None:
    seg = stream_segment_s(duration_s, segment_s, video=video, eis=eis)
    return None if seg is None else _StreamedRun(seg, meta, transient_s, **kw)


def _stream_kw(st: _StreamedRun | None, cfg: TwinConfig) -> dict[str, Any]:
    """Twin.run's ``streaming`` argument for a streamed run (none otherwise)."""
    if st is None:
        return {}
    from twin.loop import recorder as R
    dt = cfg.model.loop.controller_dt_s
    imu_hz = cfg.imu.gyro_rate_hz / (1 + cfg.imu.smplrt_div)
    return {"streaming": R.Streaming(max(1, int(round(st.segment_s / dt))), st, imu_per_tick=imu_hz * dt,
                                     max_rows=(R.MAX_TICK_ROWS, R.MAX_FINE_ROWS, R.MAX_IMU_ROWS))}


def _metrics_of(rec, st: _StreamedRun | None, meta: dict[str, Any], transient_s: float) -> dict:
    return compute_metrics(rec.ticks, rec.fine, meta, transient_s=transient_s) if st is None else st.metrics.result()


def _stream_outcome(st: _StreamedRun, rec, meta: dict[str, Any], warnings: list[str]) -> None:
    """What a streamed run says about itself in meta (and metrics.json's warnings)."""
    meta["stream"] = {**meta.get("stream", {}), "segment_s": st.segment_s, "segments": st.segments,
                      "decimation": dict(rec.decimation),
                      "note": "metrics, timeseries.csv and recording.rrd at full rate; RunResult.ticks/.fine/.imu "
                              "and the plots keep every k-th row (decimation)"}
    if st.csv is not None and st.csv.dropped:
        meta["stream"]["csv_dropped_signals"] = list(st.csv.dropped)
        warnings.append(f"timeseries.csv has no column for the controller signals {', '.join(st.csv.dropped)}: "
                        "they first appeared after the first segment of this streamed run (declare them in the "
                        "controller's `signals`)")


def _place_spooled(src: Path, dst: Path) -> None:
    """A file written during a streamed run into the output folder: a hard link (no copy) where possible."""
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)


def _spooled_recording(spooled: dict[str, Path], dst: Path, spawn: bool) -> Path:
    if "recording" not in spooled:
        raise OverrideError("this streamed run wrote no recording (run(..., record=False)); write it with rrd=False")
    _place_spooled(spooled["recording"], dst)
    if spawn:
        import sys
        print("ptz-twin: warning: --spawn: a streamed run's recording is a file; open it with the rerun viewer",
              file=sys.stderr)
    return dst
