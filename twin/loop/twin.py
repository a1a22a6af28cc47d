"""The twin: the plant (model, drives, sensors) and its multi-rate loop, which a caller can own.

    twin = Twin(config, base_trajectory, seed=0)
    twin.reset(seed=3)                         # power-on state for this seed (the constructor already did it)
    for _ in range(n):
        imu, enc, t_s = twin.observe()         # what the MCPU has at this tick
        twin.advance(my_controller.step(imu, enc, t_s))
    rec = twin.run(controller, duration_s)     # the same loop, recorded

The periods, the order of the parts within a tick and the rules they obey are in twin/loop/schedule.py; the parts
in twin/loop/parts.py. One simulation clock (the physics step h). The controller's velocity commands reach the
motion controllers after ``command_latency_s`` (I2C, Fig. 3.2), or its MCU part drives them at its own rate.
After ``mj_step`` MuJoCo's sensordata belong to the state before the step, so every IMU sample is stamped with that
state's time (docs/api_notes.md sec. 1.2). Ground truth is taken with ``mj_kinematics`` at exact times.
"""
from __future__ import annotations

import math
import os
from collections import deque
from dataclasses import dataclass, field

import mujoco
import numpy as np

from controllers.core.interface import Command, EncoderReading, ImuChunk
from controllers.core.validation import fail, finite
from twin.drives.base_servo import base_refs
from twin.drives.stepper import AxisDrive
from twin.loop.controller_port import ControllerPort
from twin.loop.parts import BaseServoPart, DrivePart, EncodersPart, ImuPart, TruthPart
from twin.loop.recorder import Recorder
from twin.loop.schedule import Schedule
from twin.plant import frames
from twin.plant.model import GIMBAL_PREFIX, ModelConfig, make_physics
from twin.sensors.camera import CameraView
from twin.sensors.encoder import EncoderParams
from twin.sensors.imu import Mpu6050Params
from twin.sensors.specific_force import true_specific_force_step


_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
#: the per-step kernels TwinConfig.kernel may name
KERNELS = ("numba", "python")


class SimulationUnstableError(RuntimeError):
    """The physics diverged (NaN/inf or MuJoCo's bad-acceleration warning): the run is stopped, not returned."""


@dataclass(frozen=True)
class TwinConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    imu: Mpu6050Params = field(default_factory=Mpu6050Params)
    pan_encoder: EncoderParams = field(default_factory=EncoderParams.pan)
    tilt_encoder: EncoderParams = field(default_factory=EncoderParams.tilt)
    initial_pan_rad: float = 0.0
    initial_tilt_rad: float = 0.0
    #: the per-physics-step kernel: "numba" (compiled, twin/loop/kernel.py) or "python" (the reference, same
    #: numbers); default from the environment variable PTZ_TWIN_KERNEL, else "numba" (docs/speed.md)
    kernel: str = field(default_factory=lambda: os.environ.get("PTZ_TWIN_KERNEL", "numba"))

    def __post_init__(self) -> None:
        for name, cls in (("model", ModelConfig), ("imu", Mpu6050Params), ("pan_encoder", EncoderParams),
                          ("tilt_encoder", EncoderParams)):
            if not isinstance(getattr(self, name), cls):
                fail("TwinConfig", name, getattr(self, name), f"a {cls.__name__}")
        if self.kernel not in KERNELS:
            fail("TwinConfig", "kernel", self.kernel, f"one of {', '.join(KERNELS)} (or set PTZ_TWIN_KERNEL)")
        finite("TwinConfig", "initial_pan_rad", self.initial_pan_rad)
        g = self.model.gimbal
        if not g.tilt_min_rad <= self.initial_tilt_rad <= g.tilt_max_rad:
            fail("TwinConfig", "initial_tilt_rad", self.initial_tilt_rad,
                 f"an angle within the tilt limits [{g.tilt_min_rad:.4f}, {g.tilt_max_rad:.4f}] rad")


class Twin:
    """The plant: model + drives + sensors, advanced one controller tick at a time (:meth:`observe`,
    :meth:`advance`) or recorded over a whole run (:meth:`run`)."""

    def __init__(self, config: TwinConfig, base_trajectory, seed: int = 0, faults=()):
        self.config, self.base_trajectory = config, base_trajectory
        from twin.faults.inject import as_faults
        self.fault_specs = as_faults(faults)     # twin/faults/: injected at the parts' periods (reset() arms them)
        mc = config.model
        self.h = mc.loop.physics_dt_s
        self.schedule = Schedule.build(mc.loop, mc.drive.command_latency_s)
        self.n_tick, self.n_enc, self.n_truth = self.schedule.n_tick, self.schedule.n_enc, self.schedule.n_truth
        self.physics = make_physics(mc)
        m, d = self.physics.model, self.physics.data
        self.m, self.d = m.ptr, d.ptr
        P = GIMBAL_PREFIX
        jid = lambda n: m.name2id(P + n, "joint")  # noqa: E731
        self.qadr = {n: int(m.jnt_qposadr[jid(n)]) for n in ("pan", "tilt", "pan_motor", "tilt_motor")}
        self.vadr = {n: int(m.jnt_dofadr[jid(n)]) for n in ("pan", "tilt", "pan_motor", "tilt_motor")}
        aid = lambda n: m.name2id(P + n, "actuator")  # noqa: E731
        self.act = {n: aid(n) for n in ("pan_stepper", "tilt_stepper", "pan_stepper_nl", "tilt_stepper_nl")}
        gyro, accel = m.name2id(P + "gyro", "sensor"), m.name2id(P + "accel", "sensor")
        self.gyro_adr, self.accel_adr = int(m.sensor_adr[gyro]), int(m.sensor_adr[accel])
        self.seed = 0
        self.reset(seed)

    # ------------------------------------------------------------------ set-up
    def _make_parts(self) -> None:
        """The loop's parts, fresh (power-on state). A new sensor is one part and one line here."""
        mc, cfg, sch, d = self.config.model, self.config, self.schedule, self.d
        g = mc.gimbal
        self.base_part = BaseServoPart(self.physics, self.base_trajectory, sch, compiled=cfg.kernel == "numba")
        self.base = self.base_part.drive
        self.drives = {"pan": AxisDrive(mc.drive.pan, g.pan_ratio, self.h, sch.n_latency),
                       "tilt": AxisDrive(mc.drive.tilt, g.tilt_ratio, self.h, sch.n_latency)}
        for axis, dr in self.drives.items():
            dr.bind(d, self.qadr[axis + "_motor"], self.vadr[axis + "_motor"], self.act[axis + "_stepper"],
                    self.act[axis + "_stepper_nl"])
        self.drive_parts = [DrivePart(a, self.drives[a], d.qpos, self.qadr[a], self.qadr[a + "_motor"])
                            for a in ("pan", "tilt")]
        self.imu_part = ImuPart(cfg.imu, self.seed, sch.n_tick, compiled=cfg.kernel == "numba")
        self.imu = self.imu_part.sensor
        self.truth = TruthPart(self.physics, sch.n_tick // sch.n_truth)
        self.body = self.truth.ids
        self.parts = [self.base_part, *self.drive_parts, self.imu_part, self.truth]
        # issue 9: mj_step + the accelerometer re-evaluated from the step's real motion (twin/sensors/specific_force.py)
        self._step = true_specific_force_step(self.m, d)
        self._kernel_args = self._bind_kernel() if self.config.kernel == "numba" else None

    def reset(self, seed: int | None = None) -> None:
        """Back to the power-on state: fresh drives and sensors (their random streams from ``seed``, default the
        last one), the base at its trajectory's start, the gimbal at the configured angles in static equilibrium."""
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"seed = {seed!r} is not allowed; expected an integer >= 0")
            self.seed = int(seed)
        mujoco.mj_resetData(self.m, self.d)
        self._make_parts()
        self.step_index = 0
        self.tick_index = 0
        self._inputs = None
        self._mcpu_messages: deque[tuple[int, Command]] = deque()
        self._mcu_message: Command | None = None
        self._reset_state(self.config.initial_pan_rad, self.config.initial_tilt_rad)
        c = self.config          # the encoders' first reading is of the settled state at t = 0
        self.encoder_part = EncodersPart(c.pan_encoder, c.tilt_encoder, self.seed, self.d.qpos, self.qadr["pan"],
                                         self.qadr["tilt"])
        self.encoders = {"pan": self.encoder_part.pan, "tilt": self.encoder_part.tilt}
        self.parts.insert(-1, self.encoder_part)
        self._arm_faults()

    # ------------------------------------------------------------------ faults (twin/faults/), at the parts' periods
    def _arm_faults(self) -> None:
        """A fresh injector for this reset (its random stream from the seed) and its recorder part."""
        self.faults = None
        m = self.m
        if not hasattr(self, "_dof_friction0"):      # the model's own joint friction (drive_obstruction changes it)
            self._dof_friction0 = (m.dof_frictionloss.copy(), m.dof_solref.copy(), m.dof_solimp.copy())
        m.dof_frictionloss[:], m.dof_solref[:], m.dof_solimp[:] = self._dof_friction0
        if self.fault_specs:
            from twin.faults.inject import FaultInjector, FaultPart
            self.faults = FaultInjector(self.fault_specs, self.seed, imu_params=self.config.imu,
                                        imu_unit=self.imu.unit, physics_dt_s=self.h)
            self.parts.append(FaultPart(self.faults))

    def _faulty_inputs(self, imu: ImuChunk, enc: EncoderReading, t_s: float):
        f = self.faults
        return (imu, enc, t_s) if f is None else (f.imu(imu, t_s), f.encoders(enc, t_s), t_s)

    def _send(self, command: Command, s0: int) -> None:
        """The MCPU's command over I2C to the two TMC4361A (lost or late under an I2C / host / chip fault)."""
        us = (command.pan_rate_rad_s, command.tilt_rate_rad_s)
        if self.faults is None:
            for dp, u in zip(self.drive_parts, us):
                dp.drive.command(s0, u)
            return
        delay = self.faults.command_delay_steps(s0 * self.h, s0, self.schedule.n_latency)
        for dp, u in zip(self.drive_parts, us):
            extra = delay[dp.axis]
            if extra is not None:
                dp.drive.command(s0, u, latency_steps=dp.drive.latency_steps + extra)

    def _drive_faults(self, t_s: float) -> None:
        if self.faults is not None:
            self.faults.drive_faults(t_s, self.drives, self.m, self.vadr)

    def _reset_state(self, pan0: float, tilt0: float) -> None:
        m, d = self.m, self.d
        g = self.config.model.gimbal        # initial angles were validated by TwinConfig
        q, qd, _ = base_refs(self.base_trajectory.sample(np.array([0.0])))
        d.qpos[self.base.qpos_adr] = q[0]
        d.qvel[self.base.dofs] = qd[0]
        for axis, angle, ratio in (("pan", pan0, g.pan_ratio), ("tilt", tilt0, g.tilt_ratio)):
            d.qpos[self.qadr[axis]] = angle
            d.qpos[self.qadr[axis + "_motor"]] = ratio * angle
            self.drives[axis].rotor_offset_rad = ratio * angle
        # Pre-load the belts and the stepper so the start is in static equilibrium (no start-up transient).
        mujoco.mj_forward(m, d)
        self._settle_statics()

    def _settle_statics(self) -> None:
        """Hold the base still for 0.2 s of simulated time with motors commanding zero velocity, then reset time."""
        d = self.d
        q, qd, qdd = base_refs(self.base_trajectory.sample(np.zeros(1)))
        for _ in range(200):
            d.ctrl[self.base.act] = q[0]
            d.qfrc_applied[self.base.dofs] = self.base.feedforward(np.zeros((1, 6)), np.zeros((1, 6)))[0]
            for dr in self.drives.values():
                dr.actuate(dr.rotor_offset_rad, 0.0)
            d.qvel[self.base.dofs] = 0.0
            mujoco.mj_step(self.m, d)
        d.qpos[self.base.qpos_adr] = q[0]
        d.qvel[self.base.dofs] = qd[0]
        d.time = 0.0
        mujoco.mj_forward(self.m, d)

    # ------------------------------------------------------------------ the loop, owned by the caller
    @property
    def t_s(self) -> float:
        """Simulated time of the current tick [s]."""
        return self.step_index * self.h

    def observe(self) -> tuple[ImuChunk, EncoderReading, float]:
        """What the MCPU has at this tick: the MPU-6050 samples since the last tick, the latest encoder reading,
        the time. Idempotent within a tick (the IMU is read once)."""
        if self._inputs is None:
            self._inputs = self._faulty_inputs(self.imu_part.read(), self.encoder_part.latest, self.t_s)
        return self._inputs

    def advance(self, command: Command, mcu=None, recorder: Recorder | None = None) -> None:
        """Run one controller tick: the MCPU's ``command`` leaves now; ``mcu`` (an McuPart) runs at its period."""
        if not isinstance(command, Command):
            raise TypeError(f"controller.step must return a controllers.interface.Command, got "
                            f"{type(command).__name__}")
        inputs = self.observe()
        i, s0, h, n_tick = self.tick_index, self.step_index, self.h, self.n_tick
        t_i = s0 * h
        if mcu is None:
            self._send(command, s0)
        else:
            self._mcpu_messages.append((s0 + self.schedule.n_latency, command))
        self._drive_faults(t_i)
        self.base_part.before_tick(s0, h)
        if mcu is None:
            for dp in self.drive_parts:
                dp.before_tick(s0, n_tick)
            if recorder is not None:
                recorder.tick(i, t_i, inputs, command, self.parts)
            self._substeps(0, n_tick)
        else:
            self._mcu_tick(mcu, i, t_i, inputs, command, recorder)
        self.step_index = s0 + n_tick
        self.tick_index = i + 1
        self._inputs = None
        self._check_stable(t_i)

    def _mcu_tick(self, mcu, i, t_i, inputs, command, recorder) -> None:
        """The tick split into MCU periods: at each, the MCU sees the encoders and the latest MCPU message that
        has arrived over I2C, and writes the TMC4361A targets (SPI: no latency)."""
        n_mcu, s0 = self.schedule.n_mcu, self.step_index
        plans = [(np.empty(self.n_tick), np.empty(self.n_tick)) for _ in self.drive_parts]
        for k0 in range(0, self.n_tick, n_mcu):
            s = s0 + k0
            while self._mcpu_messages and self._mcpu_messages[0][0] <= s:
                self._mcu_message = self._mcpu_messages.popleft()[1]
            out = mcu.step(self.encoder_part.latest, self._mcu_message, s * self.h)
            if not isinstance(out, Command):
                raise TypeError(f"mcu.step must return a controllers.interface.Command, got {type(out).__name__}")
            for dp, u, (px, pv) in zip(self.drive_parts, (out.pan_rate_rad_s, out.tilt_rate_rad_s), plans):
                dp.drive.command(s, u, latency_steps=0)
                px[k0:k0 + n_mcu], pv[k0:k0 + n_mcu] = dp.drive.plan(s, n_mcu)
                dp.x, dp.v = px, pv
            if k0 == 0 and recorder is not None:
                recorder.tick(i, t_i, inputs, command, self.parts)
            self._substeps(k0, k0 + n_mcu)

    def _bind_kernel(self) -> dict:
        """What the compiled kernel (twin/loop/kernel.py) keeps across calls: libmujoco's entry points, the
        mjData views it writes, the drives' constants and state rows, scratch."""
        from twin.loop import kernel as K
        m, d = self.m, self.d
        if float(m.opt.timestep) != self.h:
            fail("Twin", "model.opt.timestep", float(m.opt.timestep), f"model.loop.physics_dt_s = {self.h}")
        bp = self.base_part
        for idx in (bp.drive.act, bp.drive.dofs):
            if not np.array_equal(idx, np.arange(idx[0], idx[0] + 6)):
                fail("Twin", "base actuators/dofs", idx.tolist(), "six consecutive indices (twin/plant/model.py)")
        dr = (self.drives["pan"], self.drives["tilt"])
        n_enc_max = self.n_tick // self.n_enc + 2
        return dict(fn=K.entry_points(), m_addr=int(m._address), d_addr=int(d._address),
                    # the mjData arrays as numpy views, taken once (each attribute access makes a new view object)
                    views=(d.ctrl, d.qfrc_applied, d.qpos, d.qvel, d.qacc, d.sensordata, d.xpos, d.xquat),
                    b_act0=int(bp.drive.act[0]), b_dof0=int(bp.drive.dofs[0]),
                    drv_p=np.stack([x.kernel_params() for x in dr]), drv_s=np.zeros((2, K.N_STATE)),
                    v_scratch=np.empty((2, m.nv)), reads=np.empty((2, m.nsensordata)),
                    enc_buf=np.empty((n_enc_max, 3)), body_ids=self.truth._ids.astype(np.int64))

    def _substeps(self, k0: int, k1: int) -> None:
        """Physics steps k0 .. k1-1 of the current tick: the compiled kernel, or the reference (TwinConfig.kernel;
        the camera view renders from Python, so a rendered run uses the reference)."""
        ka = self._kernel_args
        if ka is None or self._view is not None:
            return self._substeps_python(k0, k1)
        from twin.loop.kernel import substeps
        d, truth, imu, enc = self.d, self.truth, self.imu_part, self.encoder_part
        if k0 == 0:
            truth.j = 0
        dpan, dtilt = self.drives["pan"], self.drives["tilt"]
        drv_s = ka["drv_s"]
        dpan.kernel_state(drv_s[0])
        dtilt.kernel_state(drv_s[1])
        bp, (pp, tp) = self.base_part, self.drive_parts
        t_end, truth.j, n_read = substeps(
            ka["fn"], ka["m_addr"], ka["d_addr"], k0, k1, self.step_index, d.time, self.h, 1.0 / self.h,
            self.n_truth, self.n_enc, *ka["views"],
            ka["b_act0"], ka["b_dof0"], bp.q_ref, bp.ff, pp.x, pp.v, tp.x, tp.v, ka["drv_p"], drv_s,
            self.gyro_adr, self.accel_adr, imu.raw, imu.raw_t, ka["body_ids"], truth.t, truth.pos, truth.quat,
            truth.j, ka["v_scratch"], ka["reads"], ka["enc_buf"], self.qadr["pan"], self.qadr["tilt"])
        dpan.kernel_load(drv_s[0])
        dtilt.kernel_load(drv_s[1])
        if t_end != d.time:
            self._check_stable(self.t_s)    # MuJoCo reset the data after a bad acceleration: that is the error
            raise RuntimeError(f"the compiled kernel's clock {t_end!r} s differs from MuJoCo's {d.time!r} s; "
                               "run with TwinConfig(kernel='python') (PTZ_TWIN_KERNEL=python)")
        eb = ka["enc_buf"]
        for r in range(n_read):
            t, q_pan, q_tilt = eb[r]
            enc.read_angles(float(t), float(q_pan), float(q_tilt))
        imu.filled = True

    def _substeps_python(self, k0: int, k1: int) -> None:
        """Physics steps k0 .. k1-1 of the current tick in Python: the reference the compiled kernel matches."""
        m, d, h = self.m, self.d, self.h
        n_truth, n_enc = self.n_truth, self.n_enc
        ctrl, qfrc, sd = d.ctrl, d.qfrc_applied, d.sensordata
        bp = self.base_part
        q_ref, ff = bp.q_ref, bp.ff
        b_act = slice(int(bp.drive.act[0]), int(bp.drive.act[-1]) + 1)
        b_dof = slice(int(bp.drive.dofs[0]), int(bp.drive.dofs[-1]) + 1)
        dpan, dtilt = self.drives["pan"], self.drives["tilt"]
        px, pv = self.drive_parts[0].x, self.drive_parts[0].v
        tx, tv = self.drive_parts[1].x, self.drive_parts[1].v
        g0, a0 = self.gyro_adr, self.accel_adr
        imu_slice = slice(g0, g0 + 6) if a0 == g0 + 3 else None
        raw, raw_t = self.imu_part.raw, self.imu_part.raw_t
        truth, view, enc = self.truth, self._view, self.encoder_part
        if k0 == 0:
            truth.j = 0
        s0 = self.step_index
        step, kin = self._step, mujoco.mj_kinematics
        for k in range(k0, k1):
            ctrl[b_act] = q_ref[k]
            qfrc[b_dof] = ff[k]
            dpan.actuate(px[k], pv[k])
            dtilt.actuate(tx[k], tv[k])
            if k % n_truth == 0:
                kin(m, d)
                truth.sample(d.time)
                if view is not None:
                    view.maybe_render(m, d)
            step()                          # the one physics step (twin/sensors/specific_force.py)
            raw_t[k] = d.time - h
            if imu_slice is not None:
                raw[k] = sd[imu_slice]
            else:
                raw[k, 0:3] = sd[g0:g0 + 3]
                raw[k, 3:6] = sd[a0:a0 + 3]
            if (s0 + k + 1) % n_enc == 0:
                enc.read((s0 + k + 1) * h)
        self.imu_part.filled = True

    _view: CameraView | None = None

    # ------------------------------------------------------------------ a whole run, recorded
    def run(self, controller, duration_s: float, desired_fn=None, progress=None,
            camera_fps: float = 0.0, camera_size: tuple[int, int] = (320, 240), eis=None, eis_start_s: float = 0.0,
            streaming=None) -> Recorder:
        """Run ``duration_s`` of simulated time from the current state. ``desired_fn(t) -> (roll, pitch, yaw)``
        [rad, NED] is the desired camera attitude used for the truth columns (LOS error); default level, looking
        north. ``camera_fps`` > 0 renders the camera's view (MuJoCo offscreen, headless with MUJOCO_GL=egl) into
        ``rec.camera_frames``. ``controller`` is a v1 or v2 controller (controllers/core/interface.py). ``eis`` (a
        controllers.eis.EisSettings) runs the MCPU's EIS on the controller's inputs (twin/loop/eis_part.py) into
        ``rec.eis``. ``streaming`` (twin/loop/recorder.py Streaming): the run in segments, handed to its sink. A
        second call continues from the current state with a fresh recorder (rows from 0, the true time)."""
        if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"duration_s = {duration_s!r} is not allowed; expected a finite number > 0")
        port = ControllerPort(controller, self.config.model.loop, self.config.model.drive.command_latency_s)
        n_ticks = int(round(duration_s / (self.n_tick * self.h)))
        rec = Recorder(n_ticks, self.n_tick // self.n_truth, self.parts, port.signals, desired_fn,
                       first_tick=self.tick_index, streaming=streaming)
        rec.placement = port.schedule.placement()
        if port.mcu is not None:
            self.schedule = port.schedule
        self.imu_part.keep = True
        self.imu_part.chunks = []          # this run's stream only
        self._view = CameraView(self.m, camera_size, camera_fps) if camera_fps > 0 else None
        eis_part = None
        if eis is not None:
            from twin.loop.eis_part import EisPart
            c = port.controller
            eis_part = EisPart(eis, c.eis_feedback if getattr(c, "mid_ranging", False) else None, start_s=eis_start_s)
        if self.faults is not None:
            self._check_restartable(port)
        last = Command(0.0, 0.0)
        open_loop = self._open_loop_command(port, eis_part, streaming)
        try:
            if open_loop is not None:
                self._run_open_loop(open_loop, rec, n_ticks, progress)
            for i in range(n_ticks if open_loop is None else 0):
                imu, enc, t_s = self.observe()
                if eis_part is not None:       # the EIS gets the MCPU's inputs only (twin/loop/eis_part.py)
                    eis_part.tick(imu, enc, t_s)
                last = self._mcpu_tick(port, imu, enc, t_s, last)
                self.advance(last, mcu=port.mcu, recorder=rec)
                rec.fine_tick(i, self.truth)
                rec.end_tick(i, self.imu_part)
                if progress is not None:
                    progress(i + 1, n_ticks)
        finally:
            view, self._view = self._view, None
            frames_ = view.close() if view is not None else None
        rec.finish(self.imu_part.stream())
        if eis_part is not None:
            rec.eis = eis_part.records()
        if frames_ is not None:
            rec.camera_frames = frames_
        return rec

    # ------------------------------------------------------------------ several ticks per compiled call (docs/speed.md)
    def _open_loop_command(self, port, eis_part, streaming) -> Command | None:
        """The command of a controller that declares it does not depend on its inputs (``constant_command``: what
        its step() returns every tick, e.g. HoldController), when the run can go several ticks per compiled call:
        the compiled kernel and no camera view, EIS, streaming, faults or MCU part. None: tick by tick."""
        c = getattr(port.controller, "constant_command", None)
        if (c is None or self._kernel_args is None or self._view is not None or eis_part is not None
                or streaming is not None or self.faults is not None or port.mcu is not None):
            return None
        if not isinstance(c, Command) or c.diagnostics or c.trajectory is not None or not (
                math.isfinite(c.pan_rate_rad_s) and math.isfinite(c.tilt_rate_rad_s)):
            raise TypeError(f"controller {port.name!r}: constant_command must be a finite Command without diagnostics "
                            f"or trajectory, got {c!r}")
        return c

    def _open_loop_buffers(self, n_ticks: int) -> dict:
        """Scratch for :meth:`_run_open_loop`'s blocks of up to ``n_ticks`` ticks (made once per twin)."""
        buf = getattr(self, "_ol_buf", None)
        if buf is None or buf["n_ticks"] != n_ticks:
            n, nv, nb = n_ticks * self.n_tick, self.m.nv, len(self.truth.FINE_BODIES)
            nf = n_ticks * (self.n_tick // self.n_truth)
            buf = self._ol_buf = dict(
                n_ticks=n_ticks, raw=np.empty((n, 6)), raw_t=np.empty(n), ff=np.empty((n, 6)), M=np.zeros((nv, nv)),
                truth_t=np.full(nf, np.nan), truth_pos=np.full((nf, nb, 3), np.nan),
                truth_quat=np.full((nf, nb, 4), np.nan), enc=np.empty((n // self.n_enc + 2, 3)),
                tick_rec=np.empty((n_ticks, 6)))
            buf["M_addr"] = int(buf["M"].ctypes.data)
        return buf

    def _run_open_loop(self, cmd: Command, rec: Recorder, n_ticks: int, progress) -> None:
        """The run's ticks in blocks of BaseServoPart.BLOCK_TICKS, one compiled call each (twin/loop/kernel.py
        ``ticks``), for a controller whose command does not depend on its inputs: the same numbers as tick by tick
        (tests/unit/twin/test_open_loop_blocks.py). Before a block: the MPU-6050 model on the previous block's
        samples (its output does not depend on the chunking), the commands of all its ticks queued and both
        drives' plans made at once (the same ramp time sums), the base references of the block. After it: the
        encoders' readings (their noise streams in time order), and the recorder's rows, as each tick would have
        published them at its start."""
        from twin.loop import kernel as K
        ka, n, h, d = self._kernel_args, self.n_tick, self.h, self.d
        B = self.base_part.BLOCK_TICKS
        buf = self._open_loop_buffers(B)
        bp, imu, enc = self.base_part, self.imu_part, self.encoder_part
        (dpan, dtilt), drv_s = (dp.drive for dp in self.drive_parts), ka["drv_s"]
        npt, qa = n // self.n_truth, self.qadr
        u = (cmd.pan_rate_rad_s, cmd.tilt_rate_rad_s)
        if n_ticks and self._inputs is None:   # what the first tick reads (the samples of the tick before this run,
            imu.read()                         # if any), unless observe() already read them for it
        prev, i = 0, 0
        while i < n_ticks:
            nb = min(B, n_ticks - i)
            N, s0, i_twin = nb * n, self.step_index, self.tick_index
            if prev:                   # what each tick of the previous block read at the next one's start
                imu.process(buf["raw_t"][:prev], buf["raw"][:prev])
            sent = s0 + n * np.arange(nb)
            plans = []
            for dp, u_axis in zip(self.drive_parts, u):
                for s in sent.tolist():
                    dp.drive.command(s, u_axis)
                plans.append(dp.drive.plan_ticks(s0, n, nb))
            (px, pv, pan_v, pan_tgt), (tx, tv, tilt_v, tilt_tgt) = plans
            q_ref, qd, qdd = bp.rows(s0, h, nb)
            dpan.kernel_state(drv_s[0])
            dtilt.kernel_state(drv_s[1])
            t_end, nf, n_read, done = K.ticks(
                ka["fn"], ka["m_addr"], ka["d_addr"], nb, n, s0, d.time, h, 1.0 / h, self.n_truth, self.n_enc,
                *ka["views"], buf["M_addr"], buf["M"], d.qfrc_bias, bp.drive.kv, qd, qdd, buf["ff"],
                ka["b_act0"], ka["b_dof0"], q_ref, px, pv, tx, tv, ka["drv_p"], drv_s, self.gyro_adr,
                self.accel_adr, buf["raw"], buf["raw_t"], ka["body_ids"], buf["truth_t"], buf["truth_pos"],
                buf["truth_quat"], ka["v_scratch"], ka["reads"], buf["enc"], qa["pan"], qa["tilt"], qa["pan_motor"],
                qa["tilt_motor"], buf["tick_rec"])
            dpan.kernel_load(drv_s[0])
            dtilt.kernel_load(drv_s[1])
            if done < nb or t_end != d.time:
                self._check_stable((s0 + (done - 1) * n) * h)
                raise RuntimeError(f"the compiled kernel's clock {t_end!r} s differs from MuJoCo's {d.time!r} s; "
                                   "run with TwinConfig(kernel='python') (PTZ_TWIN_KERNEL=python)")
            # the encoders' readings in time order (steps that are multiples of n_enc, in (s0, s0 + N]); the one in
            # effect at a tick's start is the last at or before it
            first_e = (s0 // self.n_enc + 1) * self.n_enc
            if n_read != len(range(first_e, s0 + N + 1, self.n_enc)):
                raise RuntimeError(f"the compiled kernel read the encoders {n_read} times in steps {s0}..{s0 + N}")
            enc_t = np.empty((nb, 2))
            latest, r = enc.latest, 0
            for b in range(nb):
                start = s0 + b * n
                while r < n_read and first_e + r * self.n_enc <= start:
                    t_r, q_pan, q_tilt = buf["enc"][r]
                    latest = enc.read_angles(float(t_r), float(q_pan), float(q_tilt))
                    r += 1
                enc_t[b] = latest.pan_rad, latest.tilt_rad
            for r in range(r, n_read):
                t_r, q_pan, q_tilt = buf["enc"][r]
                enc.read_angles(float(t_r), float(q_pan), float(q_tilt))
            tr_, tq, tp = buf["tick_rec"][:nb], buf["truth_quat"][:nf:npt], buf["truth_pos"][:nf:npt]
            rec.tick_rows(i_twin, {
                "t_s": (s0 + n * np.arange(nb)) * h, "pan_cmd_rad_s": np.full(nb, u[0]),
                "tilt_cmd_rad_s": np.full(nb, u[1]), "base_ref_q": q_ref[:N:n],
                "pan_rad": tr_[:, K.R_PAN], "pan_rotor_rad": tr_[:, K.R_PAN_ROTOR], "pan_target_rad_s": pan_tgt,
                "pan_ramp_rate_rad_s": pan_v, "pan_lost_steps": tr_[:, K.R_PAN_LOST],
                "tilt_rad": tr_[:, K.R_TILT], "tilt_rotor_rad": tr_[:, K.R_TILT_ROTOR], "tilt_target_rad_s": tilt_tgt,
                "tilt_ramp_rate_rad_s": tilt_v, "tilt_lost_steps": tr_[:, K.R_TILT_LOST],
                "pan_encoder_rad": enc_t[:, 0], "tilt_encoder_rad": enc_t[:, 1],
                "_cam_xquat_world_wxyz": tq[:, 3], "_base_xquat_world_wxyz": tq[:, 0], "_base_xpos_world_m": tp[:, 0]})
            rec.fine_rows(i, buf["truth_t"][:nf], buf["truth_pos"][:nf], buf["truth_quat"][:nf])
            self.step_index, self.tick_index, prev = s0 + N, i_twin + nb, N
            self._check_stable((s0 + N - n) * h)
            # the last tick's state, as tick by tick leaves it
            last = slice(N - n, N)
            bp.q_ref, bp.ff = q_ref[last], buf["ff"][last].copy()
            for dp, x, v in zip(self.drive_parts, (px, tx), (pv, tv)):
                dp.x, dp.v = x[last], v[last]
            for b in range(nb):
                i += 1
                if progress is not None:
                    progress(i, n_ticks)
        if prev:                       # the last tick's samples wait for the next observe(), as tick by tick
            imu.process(buf["raw_t"][:prev - n], buf["raw"][:prev - n])
            imu.raw[:], imu.raw_t[:] = buf["raw"][prev - n:prev], buf["raw_t"][prev - n:prev]
            imu.filled = True
        if prev:                       # the truth part's buffer holds the last tick's samples, as tick by tick
            tb = self.truth
            tb.t[:], tb.pos[:], tb.quat[:] = (buf[k][prev // self.n_truth - npt:prev // self.n_truth]
                                             for k in ("truth_t", "truth_pos", "truth_quat"))
            tb.j = npt
        self._inputs = None

    def _mcpu_tick(self, port, imu, enc, t_s: float, last: Command) -> Command:
        """The controller's step, or (a skipped tick, a restart's downtime) the last command again, which the
        injector does not send; after a downtime the controller's state is reset first."""
        f = self.faults
        if f is not None:
            if f.controller_down(t_s):
                return last
            if f.restart_due(t_s):
                port.controller.reset(self.seed)
                if port.mcu is not None:
                    port.mcu.reset(self.seed)
        return port.step(imu, enc, t_s)

    def _check_restartable(self, port) -> None:
        from twin.faults.catalogue import McpuRestart
        if any(isinstance(x, McpuRestart) for x in self.fault_specs) and not callable(
                getattr(port.controller, "reset", None)):
            from controllers.core.validation import ParameterError
            raise ParameterError(f"fault mcpu_restart needs a controller with reset(seed) (interface v2); "
                                 f"{port.name!r} has none")

    def _check_stable(self, t_s: float) -> None:
        d = self.d
        bad = int(d.warning[_BADQACC].number)
        # one reduction each: a NaN makes the max NaN (the comparison False), an inf in qpos makes the sum non-finite
        if bad or not np.abs(d.qvel).max() <= 1e4 or not math.isfinite(d.qpos.sum()):
            raise SimulationUnstableError(
                f"the simulation went unstable near t = {t_s:.3f} s (bad-acceleration warnings: {bad}, "
                f"max |qvel| = {np.nan_to_num(np.abs(d.qvel), nan=np.inf).max():.3g}); soften the belts "
                "(model.gimbal.pan_belt_stiffness_nm_rad / tilt_belt_stiffness_nm_rad) or halve the step together "
                "with the IMU's input rate (model.loop.physics_dt_s=0.0005 with imu.input_rate_hz=2000)")

    # ------------------------------------------------------------------ cross-coupling, for tests and studies
    def mass_matrix(self) -> np.ndarray:
        M = np.zeros((self.m.nv, self.m.nv))
        mujoco.mj_fullM(self.m, self.d, M)
        return M

    def pan_effective_inertia_kgm2(self) -> float:
        """Pan axis' own entry of the joint-space mass matrix at the current configuration (changes with tilt)."""
        mujoco.mj_forward(self.m, self.d)
        v = self.vadr["pan"]
        return float(self.mass_matrix()[v, v])

    def coupling_torques_nm(self) -> dict[str, float]:
        """Torques on pan and tilt from the rest of the system at the current state (not the drives).

        ``coriolis_*``: velocity-dependent part of qfrc_bias (Coriolis/centrifugal, incl. base rotation);
        ``gravity_*``: gravity part; ``base_inertial_*``: -M[axis, base] qacc_base (base acceleration reaction).
        """
        m, d = self.m, self.d
        mujoco.mj_forward(m, d)
        bias = d.qfrc_bias.copy()
        qvel = d.qvel.copy()
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        grav = d.qfrc_bias.copy()
        d.qvel[:] = qvel
        mujoco.mj_forward(m, d)
        M = self.mass_matrix()
        base_acc = d.qacc[self.base.dofs].copy()
        out = {}
        for axis in ("pan", "tilt"):
            v = self.vadr[axis]
            out[f"coriolis_{axis}_nm"] = float(-(bias[v] - grav[v]))
            out[f"gravity_{axis}_nm"] = float(-grav[v])
            out[f"base_inertial_{axis}_nm"] = float(-M[v, self.base.dofs] @ base_acc)
        return out

    # ------------------------------------------------------------------ truth helpers
    def body_R_ned_from_frd(self, body: str) -> np.ndarray:
        """Orientation of ``body`` ("base", "chassis", "pan", "tilt") as R_ned_from_frd, at the last kinematics."""
        return frames.R_ned_from_frd(self.d.xmat[self.body[body]].reshape(3, 3))

    def lost_steps(self) -> dict[str, int]:
        return {k: v.lost_steps for k, v in self.drives.items()}
