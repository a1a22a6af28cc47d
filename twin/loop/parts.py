"""The periodic parts of the loop (twin/loop/schedule.py): each owns its state, prepares what the per-step kernel
needs before a tick, and publishes its signals once per tick.

A part declares ``TICK_SIGNALS`` (name -> width, 0 for a scalar; names carry unit and frame) and implements
``publish(T, i)`` writing row i of those columns into ``T`` (the recorder's tick table). The recorder allocates the
columns from the declarations and never reads a part's internals. Adding a sensor is one part here (or in
twin/sensors/) and one line in :meth:`twin.loop.twin.Twin._make_parts`.

Everything that runs every physics step is NOT a method call per part: the parts hand arrays to the kernel
(:meth:`twin.loop.twin.Twin._substeps`) and read its output buffers, so the kernel can be compiled as one unit.
"""
from __future__ import annotations

import numpy as np

from controllers.core.interface import EncoderReading, ImuChunk
from scenarios.seeding import derived_seed
from twin.drives.base_servo import BaseDrive, base_refs
from twin.drives.stepper import AxisDrive
from twin.plant.model import GIMBAL_PREFIX
from twin.sensors.encoder import Encoder
from twin.sensors.imu import Mpu6050

_NAN = float("nan")


def interp_matrix(n: int, nodes: np.ndarray) -> np.ndarray:
    """(n, len(nodes)) weights of linear interpolation from the node steps to steps 0 .. n-1."""
    W = np.zeros((n, len(nodes)))
    for k in range(n):
        j = min(int(np.searchsorted(nodes, k, side="right")) - 1, len(nodes) - 2)
        f = (k - nodes[j]) / (nodes[j + 1] - nodes[j])
        W[k, j], W[k, j + 1] = 1.0 - f, f
    return W


class BaseServoPart:
    """The 6-DOF base along its trajectory: servo targets and inverse-dynamics feed-forward for every step.

    References are evaluated every truth period and interpolated linearly in between (the motion's content is
    < 5 Hz, so the 5 ms interpolation error is ~1e-6 of its amplitude; the nodes include the ticks). The
    trajectory is sampled for a block of ``BLOCK_TICKS`` ticks at once (one vectorized call instead of one per
    tick): a time's motion never depends on the other times of the call (tests/unit/scenarios/
    test_batch_sampling.py), so the references are the same numbers as tick by tick. The feed-forward needs the
    mass matrix and bias force at each tick's own state, so it stays per tick.
    """

    TICK_SIGNALS = {"base_ref_q": 6}
    #: ticks per trajectory call (1 s at the thesis' 20 Hz; the trajectory is defined at every time, so a block may
    #: reach past the end of the run)
    BLOCK_TICKS = 20

    def __init__(self, physics, trajectory, schedule, compiled: bool = False):
        self.drive = BaseDrive(physics)
        self.compiled = compiled             # the feed-forward's product compiled (twin/loop/kernel.py, same bits)
        self.physics, self.trajectory = physics, trajectory
        self.n_tick = schedule.n_tick
        self.nodes = np.arange(0, schedule.n_tick + 1, schedule.n_truth)
        self.W = interp_matrix(schedule.n_tick, self.nodes)
        self.q_ref = self.ff = None
        self._blk_s0, self._blk = -1, None

    def _block(self, step_index: int, h: float) -> None:
        """Sample the trajectory at the nodes of ticks step_index, step_index + n_tick, ... (BLOCK_TICKS of them),
        each tick's node times formed exactly as a single tick's (t_s + h * nodes)."""
        B, n = self.BLOCK_TICKS, self.n_tick
        t_ticks = (step_index + n * np.arange(B)) * h
        t_nodes = t_ticks[:, None] + h * self.nodes[None, :]
        q_n, qd_n, qdd_n = base_refs(self.trajectory.sample(t_nodes.ravel()))
        k = len(self.nodes)
        self._blk = tuple(np.matmul(self.W, x.reshape(B, k, 6)) for x in (q_n, qd_n, qdd_n))
        self._blk_s0 = step_index

    def rows(self, step_index: int, h: float, n_ticks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_ref, qd_ref, qdd_ref), each (n_ticks n_tick, 6), for the ticks from step_index (at most BLOCK_TICKS):
        the rows :meth:`before_tick` hands out one tick at a time (a block from step_index, sampled anew unless it
        is the current one: the same numbers either way)."""
        if self._blk is None or self._blk_s0 != step_index:
            self._block(step_index, h)
        n = n_ticks * self.n_tick
        return tuple(x.reshape(-1, 6)[:n] for x in self._blk)

    def before_tick(self, step_index: int, h: float) -> None:
        j, r = divmod(step_index - self._blk_s0, self.n_tick)
        if self._blk is None or step_index < self._blk_s0 or r or j >= self.BLOCK_TICKS:
            self._block(step_index, h)
            j = 0
        q, qd, qdd = self._blk
        self.q_ref, qd_ref, qdd_ref = q[j], qd[j], qdd[j]
        if self.compiled:                    # BaseDrive.feedforward's operations, compiled (the same bits)
            from twin.loop.kernel import base_feedforward
            dr = self.drive
            self.ff = np.empty(qd_ref.shape)
            base_feedforward(dr.mass_matrix(), int(dr.dofs[0]), dr.qfrc_bias, qd_ref, qdd_ref, dr.kv, self.ff, 0,
                             qd_ref.shape[0])
        else:
            self.ff = self.drive.feedforward(qd_ref, qdd_ref)

    def publish(self, T, i: int) -> None:
        T["base_ref_q"][i] = self.q_ref[0]


class DrivePart:
    """One axis' TMC4361A + stepper (twin/drives/stepper.py), and the truth of its joint and rotor angles."""

    def __init__(self, axis: str, drive: AxisDrive, qpos, q_joint: int, q_rotor: int):
        self.axis, self.drive, self._qpos, self._qj, self._qr = axis, drive, qpos, q_joint, q_rotor
        a = axis
        self.TICK_SIGNALS = {f"{a}_rad": 0, f"{a}_rotor_rad": 0, f"{a}_target_rad_s": 0,
                             f"{a}_ramp_rate_rad_s": 0, f"{a}_lost_steps": 0}
        self.x = self.v = None

    def before_tick(self, step_index: int, n: int) -> None:
        self.x, self.v = self.drive.plan(step_index, n)

    def publish(self, T, i: int) -> None:
        a, dr = self.axis, self.drive
        T[f"{a}_rad"][i] = self._qpos[self._qj]
        T[f"{a}_rotor_rad"][i] = self._qpos[self._qr]
        T[f"{a}_target_rad_s"][i] = dr.last_target_rad_s   # the VMAX in effect at the TMC4361A (after latency)
        T[f"{a}_ramp_rate_rad_s"][i] = dr.ramp.v
        T[f"{a}_lost_steps"][i] = dr.lost_steps


class ImuPart:
    """The MPU-6050 (twin/sensors/imu.py): the kernel stores MuJoCo's raw gyro/accel per step; at the next tick
    the sensor model turns them into the FIFO's 500 Hz output, which is the controller's :class:`ImuChunk`."""

    TICK_SIGNALS: dict[str, int] = {}

    def __init__(self, params, seed: int, n_tick: int, compiled: bool = False):
        self.sensor = Mpu6050(params, seed=seed, compiled=compiled)   # SeedSequence(seed).spawn(3): see scenarios/seeding.py
        self.raw = np.empty((n_tick, 6))     # gyro (3), accel (3) in the sensor frame, per physics step
        self.raw_t = np.empty(n_tick)         # the time of the state each sample belongs to
        self.filled = False
        self.chunks: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.keep = False

    def read(self) -> ImuChunk:
        if not self.filled:
            return ImuChunk.empty()
        t, g, a = self.process(self.raw_t, self.raw)
        return ImuChunk(t, g, a, self.sensor.temp_out_c)   # TEMP_OUT read once per tick (not in the FIFO)

    def process(self, raw_t: np.ndarray, raw: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The sensor model on raw samples (any number of ticks' worth: its output does not depend on the chunking,
        twin/sensors/imu.py), kept for the run's stream."""
        t, g, a = self.sensor.process(raw_t, raw[:, 0:3], raw[:, 3:6])
        if self.keep and len(t):
            self.chunks.append((t, g, a))
        return t, g, a

    def publish(self, T, i: int) -> None:
        pass                                  # the 500 Hz stream is recorded whole (stream()), not per tick

    def stream(self) -> dict[str, np.ndarray]:
        if not self.chunks:
            return {"t_s": np.zeros(0), "gyro_rad_s": np.zeros((0, 3)), "accel_m_s2": np.zeros((0, 3))}
        return {"t_s": np.concatenate([c[0] for c in self.chunks]),
                "gyro_rad_s": np.concatenate([c[1] for c in self.chunks]),
                "accel_m_s2": np.concatenate([c[2] for c in self.chunks])}


class EncodersPart:
    """Pan and tilt encoders (twin/sensors/encoder.py), read every ``encoder_dt_s`` by the kernel."""

    TICK_SIGNALS = {"pan_encoder_rad": 0, "tilt_encoder_rad": 0}

    def __init__(self, pan_params, tilt_params, seed: int, qpos, q_pan: int, q_tilt: int):
        self.pan = Encoder(pan_params, seed=derived_seed(seed, "encoder/pan"))
        self.tilt = Encoder(tilt_params, seed=derived_seed(seed, "encoder/tilt"))
        self._qpos, self._qp, self._qt = qpos, q_pan, q_tilt
        self.latest = self.read(0.0)

    def read(self, t_s: float) -> EncoderReading:
        q = self._qpos
        return self.read_angles(t_s, float(q[self._qp]), float(q[self._qt]))

    def read_angles(self, t_s: float, pan_true_rad: float, tilt_true_rad: float) -> EncoderReading:
        """Sample both encoders at t_s given the true joint angles then (the compiled kernel records them)."""
        self.latest = EncoderReading(pan_rad=self.pan.read(t_s, pan_true_rad),
                                     tilt_rad=self.tilt.read(t_s, tilt_true_rad), t_s=t_s)
        return self.latest

    def publish(self, T, i: int) -> None:
        T["pan_encoder_rad"][i] = self.latest.pan_rad
        T["tilt_encoder_rad"][i] = self.latest.tilt_rad


class TruthPart:
    """Ground truth: world poses of the base, chassis, pan and camera bodies, every ``truth_dt_s`` (after
    ``mj_kinematics``, exact at that time) into a per-tick buffer, and once per tick for the tick table."""

    FINE_BODIES = ("base", "chassis", "pan", "tilt")
    TICK_SIGNALS = {"_cam_xquat_world_wxyz": 4, "_base_xquat_world_wxyz": 4, "_base_xpos_world_m": 3}

    def __init__(self, physics, n_per_tick: int):
        m = physics.model
        self.m, self.d = m.ptr, physics.data.ptr
        self.ids = {n: m.name2id(n, "body") for n in ("base",)}
        self.ids.update({n: m.name2id(GIMBAL_PREFIX + b, "body") for n, b in (("chassis", "chassis"), ("pan", "pan"),
                                                                            ("tilt", "camera"))})
        self._ids = np.array([self.ids[b] for b in self.FINE_BODIES])
        self.t = np.full(n_per_tick, _NAN)
        self.pos = np.full((n_per_tick, len(self.FINE_BODIES), 3), _NAN)
        self.quat = np.full((n_per_tick, len(self.FINE_BODIES), 4), _NAN)
        self.j = 0

    def sample(self, t_s: float) -> None:
        """Called by the kernel after mj_kinematics."""
        j, d = self.j, self.d
        self.t[j] = t_s
        self.pos[j] = d.xpos[self._ids]
        self.quat[j] = d.xquat[self._ids]
        self.j = j + 1

    def publish(self, T, i: int) -> None:
        import mujoco
        mujoco.mj_kinematics(self.m, self.d)
        d = self.d
        T["_cam_xquat_world_wxyz"][i] = d.xquat[self.ids["tilt"]]
        T["_base_xquat_world_wxyz"][i] = d.xquat[self.ids["base"]]
        T["_base_xpos_world_m"][i] = d.xpos[self.ids["base"]]
