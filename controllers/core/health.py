"""Health checks a controller runs on its own inputs: what it can detect, and how it degrades instead of diverging.

Pure numpy (runs on the camera's MCPU). Each guard returns cleaned inputs and sets flags that a stack publishes in
its diagnostics (one ``health_*`` signal per symptom, 1.0 in the tick it was seen). The symptoms (the faults that
show them, twin/faults/catalogue.py):

* ``health_imu_gap``: samples missing between consecutive timestamps (a FIFO overflow, a dropped chunk). The gap
  is bridged by linear interpolation on the 500 Hz grid (gyro and accelerometer), so the attitude integrates
  through it instead of losing the rotation of every sample beyond the estimators' 50 ms cap;
* ``health_imu_stuck``: a sample identical in all six values to its predecessor, or all zero. With the MPU-6050's
  noise (gyro ~5 LSB RMS, docs/sources.md sec. 2) two identical gyro triples are rare (< 1e-3) and three in a row
  never; a stuck sample is dropped and bridged like a gap (harmless if it was a genuine repeat);
* ``health_gyro_saturated``: a gyro axis at the register's rail (>= 32767/32768 of full scale, as the thesis'
  estimator): the true rate is unknown, the axis holds its last good value (a shock is short; a real over-range
  rate is at least that);
* ``health_accel_shock``: | |f| - g | > ``accel_shock_m_s2``: not gravity; the accelerometer holds its last good
  sample (the estimators' tilt correction is slow: a held sample costs nothing);
* ``health_encoder_rejected``: an encoder reading further than ``encoder_gate_rad`` from the prediction (a spike),
  replaced by the prediction; ``health_encoder_missing``: a non-finite reading, replaced likewise;
  ``health_encoder_stuck``: a reading frozen for ``stuck_ticks`` ticks while the prediction moved
  ``stuck_motion_rad`` (a frozen encoder, or a stalled axis: the same symptom, flagged only);
* ``health_drive_mismatch``: readings outside the gate for ``persist_ticks`` ticks in a row are the truth (a stall,
  lost steps, a reset chip, lost commands): accepted, and the prediction re-synchronized to them;
* ``health_tick_late``: the time since the previous tick exceeds 1.5 periods (an overrun, a skipped tick);
* ``health_restart``: the tick after a reset that found a warm-start record (:class:`RetainedState`);
* ``health_imu_temperature``: the die temperature (TEMP_OUT) more than 1 C from the calibration's
  (:class:`TemperatureMonitor`, which also compensates the gyro bias with a thermal calibration's coefficient).

:class:`RetainedState` is what survives an MCPU restart (assumption: the MCU's retained RAM or the MCPU's flash,
written every tick): the gyro calibration, the attitude estimate and the pan encoder reading, so a
restarted controller needs neither the 2 s still window (sec. 4.5) nor a new heading origin (eq. 4.29 starts at 0
at power-on only).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.core.interface import EncoderReading, ImuChunk
from controllers.core.validation import bad, positive

#: the 16-bit ADC's largest code is 32767 of 32768 LSB (controllers/estimation/attitude.py)
SATURATION_FRACTION = 32767.0 / 32768.0
STANDARD_GRAVITY_M_S2 = 9.80665

IMU_FLAGS = ("health_imu_gap", "health_imu_stuck", "health_gyro_saturated", "health_accel_shock")
ENCODER_FLAGS = ("health_encoder_rejected", "health_encoder_missing", "health_encoder_stuck",
                 "health_drive_mismatch")
HOST_FLAGS = ("health_tick_late", "health_restart")
TEMPERATURE_FLAGS = ("health_imu_temperature",)
RESIDUAL_FLAGS = ("health_drive_residual",)
SIGNALS = (IMU_FLAGS + ENCODER_FLAGS + HOST_FLAGS + TEMPERATURE_FLAGS + RESIDUAL_FLAGS
           + ("health_imu_filled_samples",))


@dataclass(frozen=True)
class HealthSettings:
    """Thresholds of the guards (module doc).

    sample_period_s: the MPU-6050's 500 Hz output (thesis sec. 8.4). max_fill_s: the longest gap bridged
    (assumption: 0.5 s; longer, the interpolation is no better than nothing). gyro_full_scale_rad_s: +-250 deg/s
    (sec. 3.3). accel_shock_m_s2: assumption 0.5 g (a boat's lever-arm accelerations are < 0.2 g at sea state 4,
    docs/sea.md; a slam is > 2 g). encoder_gate_rad: assumption 3 deg (10x the fault-free one-tick prediction error
    measured on boat; a flipped high bit is >= 11 deg). persist_ticks: 4 ticks (0.2 s) outside the gate make a
    reading the truth. stuck_ticks / stuck_motion_rad: 3 ticks and 0.2 deg (9 counts of the 14-bit encoder).
    """

    sample_period_s: float = 0.002
    max_fill_s: float = 0.5
    gyro_full_scale_rad_s: float = math.radians(250.0)
    accel_shock_m_s2: float = 0.5 * STANDARD_GRAVITY_M_S2
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2
    encoder_gate_rad: float = math.radians(3.0)
    persist_ticks: int = 4
    stuck_ticks: int = 3
    stuck_motion_rad: float = math.radians(0.2)

    def __post_init__(self) -> None:
        c = "HealthSettings"
        for name in ("sample_period_s", "max_fill_s", "gyro_full_scale_rad_s", "accel_shock_m_s2",
                     "gravity_m_s2", "encoder_gate_rad", "stuck_motion_rad"):
            positive(c, name, getattr(self, name))
        for name in ("persist_ticks", "stuck_ticks"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise bad(c, name, v, "an integer >= 1")


class ImuGuard:
    """Cleans one chunk at a time (module doc); state carries across chunks."""

    def __init__(self, settings: HealthSettings | None = None) -> None:
        self.s = settings if settings is not None else HealthSettings()
        self.reset()

    def reset(self) -> None:
        self._last_raw: np.ndarray | None = None     # (7,) t, gyro, accel of the last sample received
        self._last_good: np.ndarray | None = None    # (7,) the last sample passed on
        self.flags = dict.fromkeys(IMU_FLAGS, False)
        self.filled = 0

    @property
    def last_good(self) -> np.ndarray | None:
        """(t, gyro (3), accel (3)) of the last sample passed on (what a warm start resumes from)."""
        return None if self._last_good is None else self._last_good.copy()

    def resume(self, last_good) -> None:
        """After a restart: continue from a retained last sample, so that the samples the FIFO kept through the
        downtime are bridged to it (a gap <= max_fill_s) instead of starting a new stream."""
        row = np.asarray(last_good, dtype=float) if last_good is not None else None
        if row is not None and row.shape == (7,) and np.isfinite(row).all():
            self._last_good, self._last_raw = row.copy(), row.copy()

    def filter(self, imu: ImuChunk) -> ImuChunk:
        s = self.s
        self.flags = dict.fromkeys(IMU_FLAGS, False)
        self.filled = 0
        n = len(imu)
        if n == 0:
            return imu
        rows = np.column_stack((np.asarray(imu.t_s, dtype=float), np.asarray(imu.gyro_rad_s, dtype=float),
                                np.asarray(imu.accel_m_s2, dtype=float)))
        prev = np.vstack((self._last_raw[None] if self._last_raw is not None else rows[:1] * np.nan, rows[:-1]))
        self._last_raw = rows[-1].copy()
        finite = np.isfinite(rows).all(axis=1)
        stuck = finite & ((rows[:, 1:] == prev[:, 1:]).all(axis=1) | (rows[:, 1:] == 0.0).all(axis=1))
        keep = finite & ~stuck
        self.flags["health_imu_stuck"] = bool(stuck.any())
        out = rows[keep].copy()
        lim = s.gyro_full_scale_rad_s * SATURATION_FRACTION
        last = self._last_good
        # The common chunk, decided on whole arrays: no axis saturated and every |a| inside the shock band with a
        # margin (1e-9 relative, far beyond the last bit by which this norm and the row's may differ), so the loop
        # below would change nothing.
        a_all = out[:, 4:7]
        quiet = not (np.abs(out[:, 1:4]) >= lim).any() and bool(
            (np.abs(np.sqrt((a_all * a_all).sum(axis=1)) - s.gravity_m_s2) < s.accel_shock_m_s2 * (1.0 - 1e-9)).all())
        for k in range(0 if quiet else out.shape[0]):   # saturated axes and shocked accelerations hold the last good
            g, a = out[k, 1:4], out[k, 4:7]
            sat = np.abs(g) >= lim
            if sat.any():
                self.flags["health_gyro_saturated"] = True
                g[sat] = last[1:4][sat] if last is not None else np.clip(g[sat], -lim, lim) * 0.999
            if abs(float(np.linalg.norm(a)) - s.gravity_m_s2) > s.accel_shock_m_s2:
                self.flags["health_accel_shock"] = True
                if last is not None:
                    a[:] = last[4:7]
            last = out[k]
        out = self._fill(out)
        if out.shape[0]:
            self._last_good = out[-1].copy()
        return ImuChunk(out[:, 0], out[:, 1:4], out[:, 4:7], imu.temperature_c)

    def _fill(self, rows: np.ndarray) -> np.ndarray:
        """Bridge gaps (> 1.5 sample periods, <= max_fill_s) by linear interpolation on the sample grid."""
        h = self.s.sample_period_s
        seq = rows if self._last_good is None else np.vstack((self._last_good[None], rows))
        if seq.shape[0] < 2:
            return rows
        dt = np.diff(seq[:, 0])
        gaps = np.flatnonzero(dt > 1.5 * h)
        if gaps.size == 0:
            return rows
        self.flags["health_imu_gap"] = True
        pieces, start = [], 0
        for i in gaps:
            pieces.append(seq[start:i + 1])
            m = int(round(dt[i] / h))
            if dt[i] <= self.s.max_fill_s and m > 1:
                f = (np.arange(1, m) / m)[:, None]
                pieces.append(seq[i] + f * (seq[i + 1] - seq[i]))
                self.filled += m - 1
            start = i + 1
        pieces.append(seq[start:])
        out = np.vstack(pieces)
        return out[1:] if self._last_good is not None else out


class EncoderGuard:
    """Gates the encoder readings against a prediction (module doc). The caller gives the prediction per axis
    (``predict``: e.g. the last accepted reading plus the commanded rate times the tick, or a drive model)."""

    AXES = ("pan", "tilt")

    def __init__(self, settings: HealthSettings | None = None) -> None:
        self.s = settings if settings is not None else HealthSettings()
        self.reset()

    def reset(self) -> None:
        self.accepted: dict[str, float | None] = {a: None for a in self.AXES}
        self._outside = {a: 0 for a in self.AXES}
        self._bridged = {a: False for a in self.AXES}
        self._frozen = {a: 0 for a in self.AXES}
        self._raw = {a: math.nan for a in self.AXES}
        self._moved = {a: 0.0 for a in self.AXES}
        self.flags = dict.fromkeys(ENCODER_FLAGS, False)

    def filter(self, enc: EncoderReading, predict: dict[str, float], wrap: dict[str, bool] | None = None,
               gate_extra_rad: dict[str, float] | None = None) -> tuple[EncoderReading, dict[str, bool]]:
        """(the reading to use, per axis: whether it is the measurement). ``predict`` [rad] per axis (NaN: no
        prediction: the reading is taken as it is); ``wrap``: compare modulo 2 pi (pan's wrapped reading)."""
        s = self.s
        self.flags = dict.fromkeys(ENCODER_FLAGS, False)
        out, measured = {}, {}
        for a in self.AXES:
            z = float(getattr(enc, f"{a}_rad"))
            p = float(predict.get(a, math.nan))
            wr = bool(wrap and wrap.get(a))
            if z == self._raw[a] and math.isfinite(p) and self.accepted[a] is not None:
                self._frozen[a] += 1
                self._moved[a] += abs(_diff(p, self.accepted[a], wr))
                if self._frozen[a] >= s.stuck_ticks and self._moved[a] >= s.stuck_motion_rad:
                    self.flags["health_encoder_stuck"] = True
            else:
                self._frozen[a], self._moved[a] = 0, 0.0
            self._raw[a] = z
            if not math.isfinite(z):
                self.flags["health_encoder_missing"] = True
                self._bridged[a] = True
                out[a], measured[a] = (p if math.isfinite(p) else (self.accepted[a] or 0.0)), False
                continue
            if not math.isfinite(p) or self._bridged[a]:     # nothing to compare with, or after a bridged gap
                self._accept(a, z)
                out[a], measured[a] = z, True
                continue
            gate = s.encoder_gate_rad + float((gate_extra_rad or {}).get(a, 0.0))
            if abs(_diff(z, p, wr)) <= gate:
                self._accept(a, z)
                out[a], measured[a] = z, True
            elif self._outside[a] + 1 >= s.persist_ticks:    # persistently elsewhere: the axis is there
                self.flags["health_drive_mismatch"] = True
                self._accept(a, z)
                out[a], measured[a] = z, True
            else:
                self._outside[a] += 1
                self.flags["health_encoder_rejected"] = True
                out[a], measured[a] = (_wrap_pi(p) if wr else p), False
        return EncoderReading(pan_rad=out["pan"], tilt_rad=out["tilt"], t_s=enc.t_s), measured

    def _accept(self, a: str, z: float) -> None:
        self.accepted[a] = z
        self._outside[a] = 0
        self._bridged[a] = False


def _wrap_pi(x: float) -> float:
    return (x + math.pi) % (2.0 * math.pi) - math.pi


def _diff(a: float, b: float, wrap: bool) -> float:
    return _wrap_pi(a - b) if wrap else a - b


class TemperatureMonitor:
    """The die temperature (TEMP_OUT, :attr:`ImuChunk.temperature_c`) against the one at the gyro's calibration.

    ``health_imu_temperature`` while | T - T_ref | > ``alarm_c`` (assumption: 1 C; the MPU-6050's ZRO moves by up
    to 0.16 deg/s per C, PS-MPU-6000A sec. 6.1: +-20 deg/s over -40 ... 85 C, so 1 C may already move the bias by
    more than the 0.01-0.02 deg/s the calibration resolves). T_ref is the first reading after power-on (the
    calibration's). :meth:`correct` removes ``tempco * (T - T_ref)`` from the gyro samples: the compensation a
    thermal calibration (:func:`fit_gyro_tempco`) makes possible; with tempco 0 (the datasheet gives no typical
    coefficient, only the range) it only flags."""

    def __init__(self, tempco_sensor_rad_s_per_c=(0.0, 0.0, 0.0), alarm_c: float = 1.0) -> None:
        c = np.asarray(tempco_sensor_rad_s_per_c, dtype=float)
        if c.shape != (3,) or not np.isfinite(c).all():
            raise bad("TemperatureMonitor", "tempco_sensor_rad_s_per_c", tempco_sensor_rad_s_per_c,
                      "3 finite numbers [rad/s per C] (sensor axes X_s, Y_s, Z_s)")
        positive("TemperatureMonitor", "alarm_c", alarm_c)
        self.tempco, self.alarm_c = c, float(alarm_c)
        self.t_ref_c: float | None = None
        self.flag = False

    def correct(self, imu: ImuChunk) -> ImuChunk:
        """The chunk with the temperature's bias change removed (unchanged without a reading)."""
        t_c = float(imu.temperature_c)
        if not math.isfinite(t_c):
            return imu                      # no reading this tick: the flag keeps its last value
        if self.t_ref_c is None:
            self.t_ref_c = t_c
        d_t = t_c - self.t_ref_c
        self.flag = abs(d_t) > self.alarm_c
        if not len(imu) or not self.tempco.any():
            return imu
        return ImuChunk(imu.t_s, np.asarray(imu.gyro_rad_s) - d_t * self.tempco, imu.accel_m_s2, t_c)


def fit_gyro_tempco(temperature_c, gyro_rad_s) -> np.ndarray:
    """Thermal calibration (the gyro at rest while its temperature changes: a climate chamber at the factory, or the
    housing warming up; PX4's thermal calibration does the same): the least-squares slope of each gyro axis on
    TEMP_OUT [rad/s per C], from per-reading means ``gyro_rad_s`` (N, 3) at ``temperature_c`` (N,)."""
    t = np.asarray(temperature_c, dtype=float)
    g = np.asarray(gyro_rad_s, dtype=float)
    ok = np.isfinite(t) & np.isfinite(g).all(axis=1)
    if ok.sum() < 3 or np.ptp(t[ok]) <= 0.0:
        raise bad("fit_gyro_tempco", "temperature_c", f"{ok.sum()} readings spanning "
                  f"{np.ptp(t[ok]) if ok.any() else 0.0:g} C", "at least 3 finite readings at different temperatures")
    A = np.column_stack((t[ok] - t[ok].mean(), np.ones(int(ok.sum()))))
    return np.linalg.lstsq(A, g[ok], rcond=None)[0][0]


class ResidualMonitor:
    """``health_drive_residual``: an axis' encoder reading departs from the stack's prediction of it by more than
    ``n_sigma`` times the residual's own running RMS (an exponential mean of r^2 over ``tau_s``, floored at the
    14-bit encoder's quantization noise, 2 pi / 2^14 / sqrt(12)): the axis did not do what was commanded, by less
    than the 3 deg gate (a chip that lost its ramp, commands that never arrived). Assumptions: 6 sigma, 5 s (the
    largest fault-free residual of predictive, 30 s, seed 0, is 2.5-3.2 RMS on the boats and 2.4 on shakespear; the
    robot arm's sudden stops exceed 6 on 85 ticks of seed 0 and 32 of seed 1, false alarms: docs/faults.md). A flagged residual does not update the RMS (a fault does
    not teach the monitor that faults are normal); nothing is flagged in the first ``warmup_s`` (assumption: 2 s,
    40 ticks). Flag only."""

    FLOOR_RAD = 2.0 * math.pi / 2 ** 14 / math.sqrt(12.0)

    def __init__(self, period_s: float, n_sigma: float = 6.0, tau_s: float = 5.0, warmup_s: float = 2.0) -> None:
        positive("ResidualMonitor", "period_s", period_s)
        positive("ResidualMonitor", "n_sigma", n_sigma)
        positive("ResidualMonitor", "tau_s", tau_s)
        self.k, self.n_sigma = min(1.0, period_s / tau_s), float(n_sigma)
        self.ms = {a: self.FLOOR_RAD ** 2 for a in EncoderGuard.AXES}
        self.warmup, self.n = int(math.ceil(warmup_s / period_s)), 0
        self.flag = False

    def update(self, residual_rad: dict[str, float]) -> bool:
        """One tick's residuals [rad] per axis; flags only after a warm-up of warmup_s (the RMS learned first)."""
        self.flag = False
        self.n += 1
        for a, r in residual_rad.items():
            if not math.isfinite(r):
                continue
            if self.n > self.warmup and r * r > self.n_sigma ** 2 * max(self.ms[a], self.FLOOR_RAD ** 2):
                self.flag = True
            else:
                self.ms[a] += max(self.k, 1.0 / self.n) * (r * r - self.ms[a])   # a plain mean at first
        return self.flag


class TickMonitor:
    """``health_tick_late`` when the time since the previous tick exceeds 1.5 periods."""

    def __init__(self, period_s: float) -> None:
        self.period_s = float(period_s)
        self.t_prev: float | None = None
        self.late = False

    def update(self, t_s: float) -> bool:
        self.late = self.t_prev is not None and t_s - self.t_prev > 1.5 * self.period_s
        self.t_prev = t_s
        return self.late


@dataclass
class RetainedState:
    """What survives an MCPU restart (module doc). ``gyro_bias_sensor_rad_s``: the calibrated gyro bias (X_s, Y_s,
    Z_s); ``yaw_rad`` and ``pan_encoder_rad``: the heading estimate and the pan reading of the last tick."""

    gyro_bias_sensor_rad_s: tuple[float, float, float] | None = None
    roll_rad: float = math.nan
    pitch_rad: float = math.nan
    yaw_rad: float = math.nan
    pan_encoder_rad: float = math.nan
    #: the estimator's own filter state, if it has one (the thesis Kalman's x and P: a restart keeps its
    #: converged covariance instead of the start-up one; the quaternion filter's q and bias)
    filter_state: tuple | None = None
    #: the last IMU sample the guard passed on, (t, gyro (3), accel (3)): the restarted guard bridges the FIFO's
    #: samples of the downtime to it (:meth:`ImuGuard.resume`)
    imu_last_sample: np.ndarray | None = None
    #: the stack's own model of what it commands (predictive: its chip models and the targets in flight), so
    #: that the drives' motion during the downtime (they keep the last target) is predicted, not re-learned
    stack_state: dict | None = None
    #: the die temperature the gyro bias was calibrated at (:class:`TemperatureMonitor`)
    temperature_ref_c: float | None = None

    @property
    def valid(self) -> bool:
        return self.gyro_bias_sensor_rad_s is not None and all(
            math.isfinite(v) for v in (self.roll_rad, self.pitch_rad, self.yaw_rad, self.pan_encoder_rad))

    def store(self, bias_sensor_rad_s, roll_rad: float, pitch_rad: float, yaw_rad: float,
              pan_encoder_rad: float) -> None:
        """Written every tick after the calibration (non-finite values are not stored)."""
        b = tuple(float(x) for x in bias_sensor_rad_s)
        vals = (float(roll_rad), float(pitch_rad), float(yaw_rad), float(pan_encoder_rad))
        if all(math.isfinite(x) for x in b + vals):
            self.gyro_bias_sensor_rad_s = b
            self.roll_rad, self.pitch_rad, self.yaw_rad, self.pan_encoder_rad = vals

    def heading_now(self, pan_encoder_rad: float) -> float:
        """The camera's yaw now: the stored one plus the pan turned since (the chassis' own turn during the
        restart is not observable: no heading reference)."""
        return self.yaw_rad + _wrap_pi(pan_encoder_rad - self.pan_encoder_rad)


def slew_bounds(chassis_rate_pan_frame_rad_s: tuple[float, float], limit_rad_s: float
                ) -> tuple[tuple[float, float], tuple[float, float]]:
    """Joint-rate bounds that keep the camera's own rate inside the gyro's range.

    The camera turns at (chassis rate + joint rate) about each joint axis: about the pan axis w_z + pan',
    about the tilt axis w_y + tilt', with (w_y, w_z) the chassis' rate in the pan frame. So pan' is bounded to
    [-L - w_z, L - w_z] and tilt' to [-L - w_y, L - w_y]: on a still base +-L; on a base turning faster than L
    the joint may follow it (the camera stays inside the range) but never add to it. The bounds always include
    0: a limit only limits, it never forces a motion (a wrong chassis rate cannot make the joint spin).
    Returns ((pan_lo, pan_hi), (tilt_lo, tilt_hi)) [rad/s]."""
    w_y, w_z = (float(x) if math.isfinite(x) else 0.0 for x in chassis_rate_pan_frame_rad_s)
    L = float(limit_rad_s)
    return ((min(-L - w_z, 0.0), max(L - w_z, 0.0)), (min(-L - w_y, 0.0), max(L - w_y, 0.0)))


def clamp(u: float, bounds: tuple[float, float]) -> float:
    lo, hi = bounds
    return lo if u < lo else (hi if u > hi else u)
