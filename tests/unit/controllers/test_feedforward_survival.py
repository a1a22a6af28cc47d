"""thesis-ff's survival mechanisms (issue 13) against closed forms and synthetic IMU chunks: the acceleration
rejection of the attitude update (controllers/estimation/attitude.py AccelRejection, off by default) and the chip
models the encoder guard predicts with (controllers/stacks/feedforward.py ChipModels)."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controllers.core.interface import ImuChunk
from controllers.core.validation import ParameterError
from controllers.estimation.attitude import (STANDARD_GRAVITY_M_S2, AccelRejection, AccelRejectionSettings,
                                             AttitudeEstimator, EstimatorSettings, YawSettings)
from controllers.models.tmc4361a import RampLimits
from controllers.registry import ControllerContext, make
from controllers.stacks.feedforward import ChipModels, FeedforwardStackConfig
from controllers.stacks.thesis import ThesisStackConfig

G = STANDARD_GRAVITY_M_S2
H_S = 0.002                    # 500 Hz (thesis sec. 8.4)
CHUNK = 25                     # samples per 20 Hz tick
DEG = math.pi / 180.0
NO_CAL = YawSettings(calibration_s=0.0)
REJECTING = EstimatorSettings(yaw=NO_CAL, accel_rejection=AccelRejectionSettings(enabled=True))


def accel_sensor(roll, pitch):
    """Specific force at rest in (X_s, Y_s, Z_s), via scipy (the test's own): f_ned = (0, 0, -g), X_s = -z_b,
    Y_s = y_b, Z_s = x_b."""
    f_b = Rotation.from_euler("ZYX", [0.0, pitch, roll]).inv().apply([0.0, 0.0, -G])
    return np.array([-f_b[2], f_b[1], f_b[0]])


def tilted_by(roll, pitch, angle_rad, axis_hint=(0.3, -0.8, 0.5)):
    """The rest specific force of (roll, pitch) turned by exactly angle_rad about an axis orthogonal to it."""
    f = accel_sensor(roll, pitch)
    axis = np.cross(f, axis_hint)
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle_rad).apply(f)


def feed(est, accel_rows, gyro_rows=None, t0=0.0, held=None):
    """Run samples through the estimator in 20 Hz chunks; returns the time after the last sample."""
    accel_rows = np.atleast_2d(accel_rows)
    n = accel_rows.shape[0]
    gyro_rows = np.zeros((n, 3)) if gyro_rows is None else np.atleast_2d(gyro_rows)
    t = t0 + H_S * np.arange(1, n + 1)
    for i in range(0, n, CHUNK):
        sl = slice(i, i + CHUNK)
        if held is not None:
            est.hold_accelerations(t[sl][held[sl]])
        est.process(ImuChunk(t[sl], gyro_rows[sl], accel_rows[sl]))
    return float(t[-1])


# ----------------------------------------------------------------------------- the gate, closed form
@pytest.mark.parametrize("roll, pitch", [(0.0, 0.0), (10 * DEG, -5 * DEG), (-30 * DEG, 40 * DEG)])
def test_gate_opens_inside_and_closes_outside_the_inclination_threshold(roll, pitch):
    """The error is the angle between the measured specific force and the one (roll, pitch) expects (eqs
    4.10-4.11 inverted): a force turned 9.9 deg away corrects, 10.1 deg does not, whatever its magnitude."""
    for angle, scale, expected in ((9.9 * DEG, 1.0, True), (10.1 * DEG, 1.0, False), (9.9 * DEG, 2.5, True),
                                   (60 * DEG, 1.0, False), (0.0, 0.3, True)):
        gate = AccelRejection(AccelRejectionSettings(enabled=True))
        a = tilted_by(roll, pitch, angle) * scale
        assert gate.accept(0.0, roll, pitch, *a, H_S) is expected, (angle, scale)
        assert gate.error_rad == pytest.approx(angle, abs=1e-7)


def test_recovery_trigger_closed_form():
    """Fusion's trigger: +dt per rejected sample, -9 dt per accepted one, clamped to [0, 5 s]. Always outside the
    gate, the first accepted sample is number 5 s / 2 ms = 2500; in recovery every sample corrects; back inside,
    recovery ends after 2500 / 9 -> 278 samples (the trigger's way back to 0)."""
    s = AccelRejectionSettings(enabled=True)
    gate = AccelRejection(s)
    bad = tilted_by(0.0, 0.0, 30 * DEG)
    good = accel_sensor(0.0, 0.0)
    n_trigger = round(s.recovery_trigger_s / H_S)
    results = [gate.accept(k * H_S, 0.0, 0.0, *bad, H_S) for k in range(n_trigger + 10)]
    first = results.index(True)
    assert abs(first - (n_trigger - 1)) <= 1          # float accumulation of 2500 x 2 ms
    assert all(results[first:]) and gate.recovering
    assert gate.trigger_s == pytest.approx(s.recovery_trigger_s)
    k = 0
    while gate.recovering:
        assert gate.accept(0.0, 0.0, 0.0, *good, H_S)
        k += 1
        assert k < 1000
    assert k == math.ceil(n_trigger / AccelRejection.RECOVERY_DECREMENT)
    assert not gate.accept(0.0, 0.0, 0.0, *bad, H_S)   # rejection works again


def test_settings_validate_themselves():
    for kw in ({"enabled": 1}, {"inclination_error_rad": 0.0}, {"inclination_error_rad": 4.0},
               {"recovery_trigger_s": -1.0}, {"recovery_trigger_s": math.nan}):
        with pytest.raises(ParameterError):
            AccelRejectionSettings(**kw)
    with pytest.raises(ParameterError):
        EstimatorSettings(accel_rejection="on")


# ----------------------------------------------------------------------------- the estimator
def _lateral_acceleration_run(settings, seconds=1.0, lateral_g=2.0):
    """A level camera that does not rotate (gyro 0) while the mast accelerates sideways (a turn's centripetal
    acceleration): the truth stays level; the accelerometer's inclination is atan(2) = 63 deg off."""
    est = AttitudeEstimator(settings)
    feed(est, np.tile(accel_sensor(0.0, 0.0), (500, 1)))                 # 1 s level, at rest
    a = accel_sensor(0.0, 0.0) + np.array([0.0, lateral_g * G, 0.0])    # +Y_s: reads as a roll
    feed(est, np.tile(a, (round(seconds / H_S), 1)), t0=1.0)
    return est


def test_rejection_keeps_the_tilt_through_a_sustained_lateral_acceleration():
    est = _lateral_acceleration_run(REJECTING)
    assert abs(est.roll_rad) < 1e-6 and abs(est.pitch_rad) < 1e-6      # gyro only: the truth (level)
    assert est.diagnostics()["accel_rejected_samples"] == 500
    thesis = _lateral_acceleration_run(EstimatorSettings(yaw=NO_CAL))  # the thesis' filter: dragged toward 63 deg
    assert abs(thesis.roll_rad) > 5 * DEG


def test_rejection_follows_the_gyro_while_it_rejects():
    """Rejecting, the filter only predicts (eq. 4.25): a 20 deg/s roll for 0.5 s with a wrong accelerometer ends at
    10 deg (the integral), within the float error."""
    est = AttitudeEstimator(REJECTING)
    feed(est, np.tile(accel_sensor(0.0, 0.0), (500, 1)))
    n = 250
    gyro = np.tile([0.0, 0.0, 20 * DEG], (n, 1))                        # Z_s = x_b: the roll rate
    a = np.tile(accel_sensor(0.0, 0.0) + [0.0, 3 * G, 0.0], (n, 1))
    feed(est, a, gyro, t0=1.0)
    assert est.roll_rad == pytest.approx(10 * DEG, abs=1e-4)            # 500 x the tiny start-up bias at most


def test_held_accelerations_do_not_correct():
    """Samples the stack names as held (the guard's replacement) do not correct, even inside the gate; the same
    samples not named do."""
    a = np.tile(accel_sensor(5 * DEG, 0.0), (500, 1))                   # 5 deg: inside the 10 deg gate
    held = AttitudeEstimator(REJECTING)
    feed(held, a, held=np.ones(500, dtype=bool))
    assert held.roll_rad == pytest.approx(5 * DEG, abs=1e-12)          # the first sample initializes, nothing after
    held._set_angles(0.0, 0.0)
    feed(held, a, t0=1.0, held=np.ones(500, dtype=bool))
    assert abs(held.roll_rad) < 1e-12 and held.diagnostics()["accel_held_samples"] == 1000
    free = AttitudeEstimator(REJECTING)
    feed(free, a)
    free._set_angles(0.0, 0.0)
    feed(free, a, t0=1.0)
    assert free.roll_rad > 0.5 * DEG


def test_recovery_pulls_a_wrong_estimate_back():
    """An estimate 30 deg off (beyond the gate: a gyro-only estimate gone wrong) is rejected-against for the 5 s
    trigger, then corrected by the recovery; without the recovery it would stay 30 deg off for ever."""
    est = AttitudeEstimator(REJECTING)
    level = np.tile(accel_sensor(0.0, 0.0), (500, 1))
    feed(est, level)
    est._set_angles(30 * DEG, 0.0)
    t = feed(est, np.tile(accel_sensor(0.0, 0.0), (2400, 1)), t0=1.0)  # 4.8 s: still rejecting
    assert est.roll_rad == pytest.approx(30 * DEG, abs=1e-9) and not est.diagnostics()["accel_recovering"]
    feed(est, np.tile(accel_sensor(0.0, 0.0), (7600, 1)), t0=t)        # 15.2 s more
    assert abs(est.roll_rad) < 1 * DEG


def test_the_thesis_keeps_its_filter():
    """Off by default: the thesis' stack builds its estimator without rejection (no signals, no gate); thesis-ff
    switches it on."""
    assert not EstimatorSettings().accel_rejection.enabled
    assert not ThesisStackConfig().estimator.accel_rejection.enabled
    assert FeedforwardStackConfig().estimator.accel_rejection.enabled
    est = AttitudeEstimator(EstimatorSettings())
    assert est._rejection is None and "accel_rejected_samples" not in est.signals
    est.hold_accelerations([0.1])                                      # a no-op when off
    assert "accel_rejected_samples" in AttitudeEstimator(REJECTING).signals


# ----------------------------------------------------------------------------- the chip models
#: a bow so steep that the S-ramp is a constant-acceleration ramp to within (AMAX^2 / BOW) ~ 1e-9
STEEP = RampLimits.symmetric(vmax=math.radians(200.0), amax=20.0, jerk=1e12)


def _trapezoid_x(v0, v1, a, t):
    """Position of a constant-acceleration ramp from v0 to v1 after t (closed form)."""
    tr = abs(v1 - v0) / a
    s = math.copysign(a, v1 - v0)
    if t <= tr:
        return v0 * t + s * t * t / 2
    return v0 * tr + s * tr * tr / 2 + v1 * (t - tr)


def test_chip_models_apply_latency_and_ramp():
    """A step command from rest at a 20 Hz tick with 8 ms of I2C latency: the axis moved A (h - L)^2 / 2 by the next
    tick; then a reversal to -V ramps through zero at AMAX."""
    h, lat, v = 0.05, 0.008, 1.0
    chips = ChipModels({"pan": STEEP, "tilt": STEEP}, lat)
    assert chips.moved(10.0) == {"pan": 0.0, "tilt": 0.0}
    chips.command(10.0, v, -v / 2)
    d = chips.moved(10.0 + h)
    assert d["pan"] == pytest.approx(_trapezoid_x(0.0, v, STEEP.amax_rad_s2, h - lat), abs=1e-8)
    assert d["tilt"] == pytest.approx(_trapezoid_x(0.0, -v / 2, STEEP.amax_rad_s2, h - lat), abs=1e-8)
    chips.command(10.0 + h, -v, 0.0)                    # reversal: pan from wherever its ramp is at t + h + L
    d2 = chips.moved(10.0 + 2 * h)
    v_at = min(v, STEEP.amax_rad_s2 * (h))              # pan's rate when the reversal arrives (t0 + h + L)
    x_at = _trapezoid_x(0.0, v, STEEP.amax_rad_s2, h)   # its position then, from the first arrival
    expected = x_at + _trapezoid_x(v_at, -v, STEEP.amax_rad_s2, h - lat) - d["pan"]
    assert d2["pan"] == pytest.approx(expected, abs=1e-8)
    assert abs(d2["pan"] - (-v * h)) > 0.05             # the commanded rate alone (the old prediction): 0.08 rad off


def test_chip_models_survive_a_restart_in_the_retained_state():
    chips = ChipModels({"pan": STEEP, "tilt": STEEP}, 0.008)
    chips.moved(0.0)
    chips.command(0.0, 1.0, 0.0)
    chips.moved(0.05)
    st = chips.state()
    again = ChipModels({"pan": STEEP, "tilt": STEEP}, 0.008)
    again.restore(st)
    assert again.moved(0.1) == chips.moved(0.1)


def test_thesis_ff_gets_the_drive_limits_from_the_context():
    ctx = ControllerContext(drive_limits={"pan": STEEP, "tilt": STEEP}, command_latency_s=0.008)
    ff = make("thesis-ff", ctx, {})
    assert ff.config.drive_limits == {"pan": STEEP, "tilt": STEEP} and ff._chips is not None
    assert make("thesis-ff", ControllerContext(), {})._chips is None     # no limits: last reading + command
    for kw in ({"drive_limits": {"pan": STEEP}}, {"drive_limits": {"pan": 1, "tilt": 2}},
               {"command_latency_s": 0.05}, {"command_latency_s": -0.001}):
        with pytest.raises(ParameterError):
            FeedforwardStackConfig(**kw)


def test_thesis_ff_names_the_samples_its_guard_holds():
    """The stack tells the estimator which samples' accelerations its ImuGuard replaces (| |f| - g | > 0.5 g, the
    guard's rule): exactly those, chunk by chunk."""
    from controllers.core.interface import EncoderReading
    ff = make("thesis-ff", ControllerContext(drive_limits={"pan": STEEP, "tilt": STEEP}), {})
    t = 0.002 * np.arange(1, CHUNK + 1)
    a = np.tile(accel_sensor(0.0, 0.0), (CHUNK, 1))
    a[[3, 4, 10]] *= [[1.6], [0.4], [1.45]]               # 0.6 g over, 0.6 g under, 0.45 g over (inside)
    ff.step(ImuChunk(t, np.zeros((CHUNK, 3)), a), EncoderReading(0.0, 0.0, t[-1]), t[-1])
    assert ff.estimator._rejection.held_t_s == frozenset(t[[3, 4]].tolist())
    ff.step(ImuChunk(t + 0.05, np.zeros((CHUNK, 3)), np.tile(accel_sensor(0.0, 0.0), (CHUNK, 1))),
            EncoderReading(0.0, 0.0, t[-1] + 0.05), t[-1] + 0.05)
    assert ff.estimator._rejection.held_t_s == frozenset()


class _Drive:
    """The test's own drive: each target applied ``latency_s`` after it was sent, the rate slewing toward it at
    a_max (trapezoidal integration, 0.1 ms steps)."""

    def __init__(self, a_max, latency_s, h_s=1e-4):
        self.a, self.lat, self.h = a_max, latency_s, h_s
        self.t = self.x = self.v = self.u = 0.0
        self.pending = []

    def send(self, t_s, u):
        self.pending.append((t_s + self.lat, u))

    def _run_to(self, t_s):
        while self.t < t_s - 1e-12:
            v_new = self.v + min(max(self.u - self.v, -self.a * self.h), self.a * self.h)
            self.x += (self.v + v_new) / 2 * self.h
            self.v, self.t = v_new, self.t + self.h

    def at(self, t_s):
        while self.pending and self.pending[0][0] <= t_s:
            t_a, u = self.pending.pop(0)
            self._run_to(t_a)
            self.u = u
        self._run_to(t_s)
        return self.x


def test_the_encoder_guard_accepts_a_drive_that_follows_its_ramp():
    """A 57 deg pan goal from rest: the commands jump to the 200 deg/s limit, the axis (:class:`_Drive`, AMAX =
    10 rad/s^2, 8 ms of latency) needs 0.35 s to reach it. Its true readings must all be accepted; the old
    prediction (last reading + commanded rate) is several degrees off from the second tick on and rejects them."""
    from controllers.core.interface import EncoderReading
    lim = RampLimits.symmetric(vmax=math.radians(200.0), amax=10.0, jerk=1e12)
    ff = make("thesis-ff", ControllerContext(drive_limits={"pan": lim, "tilt": lim}, command_latency_s=0.008),
              {"estimator.yaw.calibration_s": 0.0, "desired_yaw_rad": 1.0})
    drive = _Drive(lim.amax_rad_s2, 0.008)
    level = np.tile(accel_sensor(0.0, 0.0), (CHUNK, 1))
    rejected, cmds = [], []
    for k in range(1, 21):
        t_k = 0.05 * k
        t = t_k - 0.05 + 0.002 * np.arange(1, CHUNK + 1)
        cmd = ff.step(ImuChunk(t, np.zeros((CHUNK, 3)), level), EncoderReading(drive.at(t_k), 0.0, t_k), t_k)
        rejected.append(cmd.diagnostics["health_encoder_rejected"])
        cmds.append(cmd.pan_rate_rad_s)
        drive.send(t_k, cmd.pan_rate_rad_s)
    assert max(abs(c) for c in cmds) == pytest.approx(math.radians(200.0))    # the test slews at the limit
    assert not any(rejected), rejected
