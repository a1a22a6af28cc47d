"""Power-on self-calibration (controllers/calibration/) against an independent forward model.

The readings come from this file's own model of the gimbal (scipy Rotation: chassis attitude ZYX in NED, then
pan about the chassis' down axis and tilt about the panned right axis; the sensor frame X_s up, Y_s right, Z_s
optical written out from thesis sec. 4.1) and of the MPU-6050's error model (a = b + M f, PS-MPU-6000A sec. 6.2).
Checked: the fit recovers a known offset, scale and cross-axis terms and the base's tilt; the regressor loses rank
exactly where the geometry says (with the null directions derived by hand below); the reported 1-sigma matches a
Monte Carlo; the moves land on their goal on the TMC4361A model; and the predictive stack's sweep, closed over a
perfect plant, starts its filter at the true attitude with the true correction.
"""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from controllers.calibration.gyro import GyroCorrection, fit_gyro, joint_rotation_increment
from controllers.calibration.solver import (DEFAULT_FREE, PARAM_NAMES, UNOBSERVABLE_ON_LEVEL_BASE, AccelCorrection,
                                            fit, observability)
from controllers.calibration.sweep import SweepSettings, move_target, sweep_budget_s
from controllers.core.interface import EncoderReading, ImuChunk
from controllers.core.validation import ParameterError
from controllers.models.ramp_inversion import RampModel
from controllers.models.tmc4361a import RampLimits
from controllers.registry import ControllerContext, make

G = 9.80665
MG = 1e-3 * G
D = math.radians
#: sensor axes in FRD body coordinates (thesis sec. 4.1): X_s up = -z_b, Y_s right = y_b, Z_s optical = x_b
SENSOR_AXES_BODY = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
#: the TMC4361A registers of the twin's default drives (twin/plant/params.py: pan's profile, tilt's fitted 0.25 x
#: AMAX/DMAX, VMAX 700 / 500 deg/s), written out so this unit test does not import the twin
PAN = RampLimits(D(700.0), 20.0, 25.0, 1200.0, 120.0, 1000.0, 150.0)
TILT = RampLimits(D(500.0), 5.0, 6.25, 1200.0, 120.0, 1000.0, 150.0)
DEFAULT_POSES = [(0.0, D(-5.0))] + list(SweepSettings().poses_rad) + [(0.0, D(-5.0))]


def camera_rotation(pan, tilt, base_rpy=(0.0, 0.0, 0.0)):
    """NED <- camera FRD: the chassis (aerospace ZYX yaw, pitch, roll), then pan (z, down) and tilt (y, right);
    pan and tilt may be arrays, base_rpy one triple or one per pose."""
    rpy = np.asarray(base_rpy, dtype=float)
    chassis = Rotation.from_euler("ZYX", rpy[..., ::-1])
    return chassis * Rotation.from_euler("ZY", np.column_stack([np.atleast_1d(pan), np.atleast_1d(tilt)]))


def readings(poses, b, M, base_rpy=(0.0, 0.0, 0.0)):
    """What the accelerometer reads at rest: f = -g (NED up) in sensor axes, then a = b + M f."""
    p = np.asarray(poses, dtype=float).reshape(-1, 2)
    f_body = camera_rotation(p[:, 0], p[:, 1], base_rpy).inv().apply([0.0, 0.0, -G])
    return np.asarray(b) + (f_body @ SENSOR_AXES_BODY.T) @ np.asarray(M).T


def a_unit(seed=3, y_column=False):
    """A unit of the datasheet's size: offsets ~ 20 mg, scale ~ 2 %, cross-axis ~ 1.5 %."""
    rng = np.random.default_rng(seed)
    b = rng.normal(0.0, 20.0 * MG, 3)
    M = np.eye(3) + rng.normal(0.0, 0.015, (3, 3)) + np.diag(rng.normal(0.0, 0.02, 3))
    if not y_column:
        M[:, 1] = [0.0, 1.0, 0.0]
    return b, M


# ----------------------------------------------------------------------------------------------- the fit
def test_the_fit_recovers_offset_cross_axis_and_base_tilt_from_exact_readings():
    b, M = a_unit()
    base = (D(2.0), D(-1.5), D(37.0))          # a tilted quay; the heading cannot matter
    f = fit(DEFAULT_POSES, readings(DEFAULT_POSES, b, M, base))
    assert f.full_rank and f.residual_rms_m_s2 < 1e-9
    np.testing.assert_allclose(f.offset_m_s2, b, atol=1e-9)
    np.testing.assert_allclose(f.matrix, M, atol=1e-10)
    assert f.base_tilt_rad == pytest.approx(base[:2], abs=1e-10)
    # the correction turns every reading back into the true specific force (at any pose, also unvisited ones)
    poses = [(D(33.0), D(-20.0)), (D(-120.0), D(10.0))]
    f_true = readings(poses, np.zeros(3), np.eye(3), base)
    np.testing.assert_allclose(f.correction().apply(readings(poses, b, M, base)), f_true, atol=1e-8)


def test_the_y_column_is_invisible_on_a_level_base():
    """Two units differing only in how they respond to a Y_s specific force read the same at every pose of a level
    base (the tilt axis is Y_s and the pan axis vertical: gravity never has a Y_s component), and the fit of
    either recovers the observable terms exactly."""
    b, M = a_unit(y_column=True)
    M0 = M.copy()
    M0[:, 1] = [0.0, 1.0, 0.0]
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(-math.pi, math.pi, 40), rng.uniform(D(-90.0), D(20.0), 40)])
    np.testing.assert_allclose(readings(poses, b, M), readings(poses, b, M0), atol=1e-12)
    f = fit(DEFAULT_POSES, readings(DEFAULT_POSES, b, M))
    np.testing.assert_allclose(f.offset_m_s2, b, atol=1e-9)
    np.testing.assert_allclose(f.matrix[:, [0, 2]], M[:, [0, 2]], atol=1e-10)


# ----------------------------------------------------------------------------------------------- observability
def _si_null(obs):
    """The null vectors in SI parameter units (observability scales the columns by the typical sizes)."""
    from controllers.calibration.solver import _SCALE
    idx = [PARAM_NAMES.index(n) for n in obs.free]
    return obs.null_space * _SCALE[idx]


def test_the_default_sweep_observes_everything_but_the_y_column():
    o = observability(DEFAULT_POSES)
    assert o.rank == 11 and o.null_parameters() == set(UNOBSERVABLE_ON_LEVEL_BASE)
    assert observability(DEFAULT_POSES, DEFAULT_FREE).full_rank


def test_a_tilt_sweep_at_one_pan_confuses_the_base_tilt_with_the_sensor():
    """At pan 0 a base roll phi adds -g sin(phi) to Y_s at every tilt (R_x(phi) (0, 0, -g) = (0, -g sin, -g cos)):
    the null direction db_y = g dphi. A base pitch theta adds to every tilt: f = g (cos(t+theta), 0, sin(t+theta)),
    whose first-order change g theta (-sin t, 0, cos t) a skew E cancels with dE_xz = theta, dE_zx = -theta."""
    poses = [(0.0, D(t)) for t in (-5.0, 15.0, -45.0, -85.0)]
    o = observability(poses, DEFAULT_FREE)
    assert o.rank == len(DEFAULT_FREE) - 2
    null = _si_null(o)
    col = {n: i for i, n in enumerate(o.free)}

    def in_null(v):          # v lies in the span of the null vectors
        v = v / np.linalg.norm(v)
        return np.linalg.norm(null.T @ np.linalg.lstsq(null.T, v, rcond=None)[0] - v) < 1e-6

    roll = np.zeros(len(o.free))
    roll[col["b_y"]], roll[col["base_roll"]] = G, 1.0
    pitch = np.zeros(len(o.free))
    pitch[col["E_xz"]], pitch[col["E_zx"]], pitch[col["base_pitch"]] = 1.0, -1.0, 1.0
    assert in_null(roll) and in_null(pitch)
    wrong = roll.copy()
    wrong[col["b_y"]] = -G
    assert not in_null(wrong)
    # pans 180 deg apart turn both base terms over in the sensor and separate them
    assert observability(poses + [(math.pi, D(-45.0)), (math.pi, D(15.0))], DEFAULT_FREE).full_rank


def test_a_pan_sweep_at_one_tilt_cannot_separate_the_offset():
    """On a level base pan turns the sensor about the vertical: gravity stays put in the sensor and only the sum
    b + E f at that tilt is seen (3 numbers) besides the base's tilt (2): rank 5."""
    poses = [(D(p), D(-5.0)) for p in (0.0, 90.0, 180.0, 270.0)]
    o = observability(poses, DEFAULT_FREE)
    assert o.rank == 5
    assert {"b_x", "b_y", "b_z"} <= o.null_parameters()


def test_the_reported_sigma_is_the_scatter_of_the_fit():
    """1-sigma from the residual and the Jacobian against 400 noisy fits (pose means with 0.28 mg of noise, the
    MPU-6050's 400 ug/sqrt(Hz) over a 1 s window)."""
    b, M = a_unit(seed=5)
    clean = readings(DEFAULT_POSES, b, M, (D(0.5), D(-0.3), 0.0))
    rng = np.random.default_rng(11)
    fits = [fit(DEFAULT_POSES, clean + rng.normal(0.0, 0.28 * MG, clean.shape)) for _ in range(400)]
    est = np.array([f.theta for f in fits])
    sigma = np.sqrt(np.mean(np.array([f.sigma for f in fits]) ** 2, axis=0))
    idx = [PARAM_NAMES.index(n) for n in DEFAULT_FREE]
    ratio = est[:, idx].std(axis=0) / sigma[idx]
    assert np.all((ratio > 0.8) & (ratio < 1.25)), dict(zip(DEFAULT_FREE, ratio.round(2)))
    assert np.all(np.isnan(fits[0].sigma[[PARAM_NAMES.index(n) for n in UNOBSERVABLE_ON_LEVEL_BASE]]))


def test_correction_inverts_the_error_model_and_validates():
    b, M = a_unit()
    f_s = np.array([[G, 0.1, -0.3], [0.2, -G, 1.0]])
    c = AccelCorrection.from_arrays(b, np.linalg.inv(M))
    np.testing.assert_allclose(c.apply(b + f_s @ M.T), f_s, atol=1e-12)
    with pytest.raises(ParameterError, match="AccelCorrection.matrix_inverse"):
        AccelCorrection.from_arrays(b, 2.0 * np.eye(3))
    with pytest.raises(ParameterError, match="AccelCorrection.offset_m_s2"):
        AccelCorrection.from_arrays([np.nan, 0.0, 0.0], np.eye(3))
    with pytest.raises(ParameterError, match="poses_rad"):
        fit([(0.0, math.nan)], np.zeros((1, 3)))
    with pytest.raises(ParameterError, match="SweepSettings.poses_rad"):
        SweepSettings(poses_rad=((0.0, D(25.0)),))     # beyond the +20 deg stop (eq. 3.2)


# ----------------------------------------------------------------------------------------------- moves
@pytest.mark.parametrize("limits, goal, cruise", [(PAN, math.pi, 2.5), (TILT, D(-100.0), 1.5), (TILT, D(3.0), 1.5)])
def test_a_move_lands_on_its_goal_at_rest(limits, goal, cruise):
    """Targets every 50 ms, each applied 8 ms later: the chip model stops on the goal, never faster than cruise."""
    m = RampModel(limits)
    pending, peak = [], 0.0
    for k in range(200):
        t = 0.05 * k
        while pending and pending[0][0] <= t:
            m.advance_until(pending[0][0])
            m.set_target(pending.pop(0)[1])
        m.advance_until(t)
        mm = RampModel.from_model(m)
        for t_a, v in pending:
            mm.advance_until(t_a)
            mm.set_target(v)
        mm.advance_until(t + 0.008)
        v = move_target(mm, goal, cruise, 0.05)
        peak = max(peak, abs(v))
        pending.append((t + 0.008, v))
    assert m.v == 0.0 and m.x == pytest.approx(goal, abs=1e-6) and peak <= cruise


# ----------------------------------------------------------------------------------------------- the stack
def _run_stack_on_a_perfect_plant(b, M, gyro_bias, base, start=(D(10.0), D(-5.0)), roll_rate=None, gyro_M=None):
    """The predictive stack's sweep closed over this file's plant: the chips execute its targets after 8 ms
    (RampModel), the encoders read the joints exactly, the IMU reads the forward model at 500 Hz (at rest: gravity;
    moving: the joint rates in the gyro, gravity at the instantaneous pose). ``base`` is (roll, pitch, yaw) or a
    function of time giving it, with ``roll_rate`` its roll rate (a rocking base); ``gyro_M``: the gyro's
    sensitivity matrix (g = bias + M w, sensor frame; default I)."""
    ctx = ControllerContext(period_s=0.05, drive_limits={"pan": PAN, "tilt": TILT}, command_latency_s=0.008)
    stack = make("predictive", ctx, {})
    stack.reset(0)
    plant = {"pan": RampModel(PAN), "tilt": RampModel(TILT)}
    pending = []
    base_at = base if callable(base) else (lambda t: base)
    t_prev = None
    for k in range(int(math.ceil(stack.power_on_still_s / 0.05)) + 2):
        t = 0.05 * k
        ts = np.arange(t_prev + 0.002, t + 1e-9, 0.002) if t_prev is not None else np.zeros(0)
        q = np.zeros((ts.size, 4))                    # pan, tilt, their rates at each sample
        for j, ti in enumerate(ts):
            while pending and pending[0][0] <= ti:
                t_a, vp, vt = pending.pop(0)
                for a, v in (("pan", vp), ("tilt", vt)):
                    plant[a].advance_until(t_a)
                    plant[a].set_target(v)
            for m in plant.values():
                m.advance_until(ti)
            q[j] = (start[0] + plant["pan"].x, start[1] + plant["tilt"].x, plant["pan"].v, plant["tilt"].v)
        acc = readings(q[:, :2], b, M, np.array([base_at(ti) for ti in ts]).reshape(-1, 3) if callable(base) else base)
        joints = Rotation.from_euler("ZY", q[:, :2]).inv() if ts.size else None      # camera <- chassis
        gyr = np.zeros((ts.size, 3))
        if ts.size:
            w_ch = np.column_stack([np.zeros(ts.size), np.zeros(ts.size), q[:, 2]])
            if roll_rate is not None:
                w_ch[:, 0] = [roll_rate(ti) for ti in ts]
            w_body = joints.apply(w_ch) + np.column_stack([np.zeros(ts.size), q[:, 3], np.zeros(ts.size)])
            gyr = gyro_bias + (w_body @ SENSOR_AXES_BODY.T) @ (np.eye(3) if gyro_M is None else gyro_M).T
        for m in plant.values():
            m.advance_until(t)
        imu = ImuChunk(ts, gyr.reshape(-1, 3), np.asarray(acc).reshape(-1, 3))
        enc = EncoderReading(wrap_pi(start[0] + plant["pan"].x), start[1] + plant["tilt"].x, t)
        cmd = stack.step(imu, enc, t)
        pending.append((t + 0.008, cmd.pan_rate_rad_s, cmd.tilt_rate_rad_s))
        t_prev = t
    return stack, start[0] + plant["pan"].x, start[1] + plant["tilt"].x


def wrap_pi(a):
    """The pan encoder's range [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_the_stacks_sweep_starts_the_filter_at_the_true_attitude_with_the_true_correction():
    b, M = a_unit(seed=8)
    gyro_bias = np.radians([0.5, -0.3, 0.2])
    base = (D(1.5), D(-2.0), 0.0)
    stack, pan_end, tilt_end = _run_stack_on_a_perfect_plant(b, M, gyro_bias, base)
    rep = stack.calibration_report()
    assert rep["applied"] and rep["rank"] == 11 and rep["residual_mg"] < 1e-3
    assert rep["sweep_end_s"] <= rep["duration_s"] + 1e-9
    np.testing.assert_allclose(np.array(rep["accel_offset_mg"]) * MG, b, atol=1e-3 * MG)
    np.testing.assert_allclose(np.radians(rep["gyro_bias_dps"]), gyro_bias, atol=1e-9)
    assert (rep["base_tilt_deg"]["roll"], rep["base_tilt_deg"]["pitch"]) == pytest.approx(np.degrees(base[:2]),
                                                                                           abs=1e-4)
    # back at the start pose; the filter's attitude = the truth with the heading of the start pose as 0
    assert (wrap_pi(pan_end - D(10.0)), tilt_end) == pytest.approx((0.0, D(-5.0)), abs=1e-4)
    est = stack.estimator
    truth = camera_rotation(pan_end, tilt_end, base).as_matrix()[0]
    yaw0 = camera_rotation(D(10.0), D(-5.0), base).as_euler("ZYX")[0, 0]
    truth = Rotation.from_euler("Z", -yaw0).as_matrix() @ truth
    angle = Rotation.from_matrix(est.R_ned_body.T @ truth).magnitude()
    assert angle < D(1e-3)
    np.testing.assert_allclose(est.gyro_bias_sensor_rad_s, gyro_bias, atol=1e-9)
    np.testing.assert_allclose(est.accel_correction.apply(readings([(pan_end, tilt_end)], b, M, base)),
                               readings([(pan_end, tilt_end)], np.zeros(3), np.eye(3), base),
                               atol=1e-3 * MG)


def test_a_base_that_moves_during_the_sweep_is_refused():
    """The same sweep on a base rocking 0.1 deg in roll at 0.2 Hz (a quay with a little swell) is not applied."""
    b, M = a_unit(seed=8)
    w = 2 * math.pi * 0.2
    stack, _, _ = _run_stack_on_a_perfect_plant(b, M, np.zeros(3), lambda t: (D(0.1) * math.sin(w * t), 0.0, 0.0),
                                                roll_rate=lambda t: D(0.1) * w * math.cos(w * t))
    rep = stack.calibration_report()
    assert rep["applied"] is False and ("residual" in rep["reason"] or "scatter" in rep["reason"])
    assert stack.estimator.accel_correction is None


def test_the_budget_covers_the_worst_start_and_grows_with_the_dwell():
    s = SweepSettings()
    base = sweep_budget_s(s, PAN, TILT, 0.05, 0.008)
    longer = sweep_budget_s(SweepSettings(dwell_s=2.0), PAN, TILT, 0.05, 0.008)
    assert longer == pytest.approx(base + 7 * 1.0)            # 7 windows of 1 s more (the last one is the budget's)
    assert 15.0 < base < 40.0


def test_the_filter_uses_the_correction_on_every_later_sample():
    """A still camera whose accelerometer reads 10 mg off and 1.5 % cross-axis: started at the true attitude with
    the true correction the filter stays there (its gravity is the truth); without the correction it walks to the
    biased direction, ~0.9 deg away, with its k_p = 0.227 1/s time constant of 4.4 s."""
    from controllers.estimation.quaternion import QuaternionAttitude
    b = np.array([3.0, 8.0, -6.0]) * MG
    M = np.eye(3) + np.array([[0.0, 0.0, 0.015], [0.015, 0.0, 0.0], [-0.01, 0.0, 0.0]])
    pose = (D(20.0), D(-10.0))
    truth = camera_rotation(*pose).as_matrix()[0]
    t = np.arange(1, 15001) * 0.002                        # 30 s at 500 Hz
    a = np.tile(readings([pose], b, M), (t.size, 1))
    out = {}
    for name, corr in (("with", AccelCorrection.from_arrays(b, np.linalg.inv(M))), ("without", None)):
        f = QuaternionAttitude()
        f.start_calibrated(truth, np.zeros(3), corr)
        for i in range(0, t.size, 25):
            f.update(ImuChunk(t[i:i + 25], np.zeros((25, 3)), a[i:i + 25]))
        out[name] = math.degrees(Rotation.from_matrix(f.R_ned_body.T @ truth).magnitude())
    assert out["with"] < 1e-3 and out["without"] > 0.5, out


# ----------------------------------------------------------------------------------------------- the gyro's matrix
def a_gyro_unit(seed=11):
    """A gyro of the datasheet's size (PS-MPU-6000A sec. 6.1: scale +-3 %, cross-axis +-2 %)."""
    rng = np.random.default_rng(seed)
    return np.eye(3) + rng.uniform(-0.02, 0.02, (3, 3)) + np.diag(rng.uniform(-0.03, 0.03, 3))


@pytest.mark.parametrize("tilt", [D(-85.0), D(-5.0), D(15.0)])
def test_a_one_joint_move_integrates_to_the_rotation_vector(tilt):
    """For a move of one joint the body-fixed axis does not turn, so int w dt is the rotation vector of the
    camera's relative rotation (scipy, this file's gimbal model), in sensor axes."""
    for p0, p1, t0, t1 in ((D(30.0), D(200.0), tilt, tilt), (D(30.0), D(30.0), tilt, tilt + D(-40.0))):
        rel = camera_rotation(p0, t0).inv() * camera_rotation(p1, t1)
        k = joint_rotation_increment(p0, t0, p1, t1)
        np.testing.assert_allclose(k, SENSOR_AXES_BODY @ rel.as_rotvec()[0], atol=1e-12)


def test_fit_gyro_recovers_the_matrix_and_keeps_unexcited_columns_nominal():
    M = a_gyro_unit()
    rng = np.random.default_rng(2)
    K = rng.normal(0.0, 2.0, (7, 3))
    f = fit_gyro(K, K @ M.T)
    assert f.full_rank and f.residual_rms_rad < 1e-12
    np.testing.assert_allclose(f.matrix, M, atol=1e-12)
    # tilt moves only (Y_s): the Y column is found, the X and Z columns keep the nominal (minimum norm)
    Ky = np.outer([1.0, -0.7, 0.4], [0.0, 1.0, 0.0])
    fy = fit_gyro(Ky, Ky @ M.T)
    assert fy.rank == 1 and not fy.full_rank
    np.testing.assert_allclose(fy.matrix[:, 1], M[:, 1], atol=1e-12)
    np.testing.assert_allclose(fy.matrix[:, [0, 2]], np.eye(3)[:, [0, 2]], atol=1e-12)
    with pytest.raises(ParameterError):
        fit_gyro(K[:, :2], K[:, :2])


def test_gyro_correction_inverts_the_error_model_and_validates():
    M, b = a_gyro_unit(), np.radians([0.4, -0.2, 0.3])
    w = np.random.default_rng(4).normal(0.0, 1.0, (50, 3))
    c = GyroCorrection.from_arrays(np.linalg.inv(M), b)
    np.testing.assert_allclose(c.apply(b + w @ M.T), w + b, atol=1e-12)    # the offset stays for the filter
    with pytest.raises(ParameterError):
        GyroCorrection.from_arrays(np.eye(3) * 1.5, b)


@pytest.mark.parametrize("start_tilt", [D(-5.0), D(-40.0), D(18.0), D(-85.0)])
def test_the_stacks_sweep_finds_the_gyros_matrix_and_corrects_with_it(start_tilt):
    """The sweep closed over the perfect plant with a gyro of datasheet-size errors: the fitted M within 1e-3 of
    the truth per entry (a tenth of the errors; 0.06 deg over a 60 deg excursion; what remains is the trapezoid of
    the return move, where pan and tilt move together, at the 20 Hz encoder ticks) and the stack's readings after
    the sweep corrected by it."""
    b, M = a_unit(seed=8)
    Mg, gyro_bias = a_gyro_unit(), np.radians([0.5, -0.3, 0.2])
    stack, _, _ = _run_stack_on_a_perfect_plant(b, M, gyro_bias, (D(1.5), D(-2.0), 0.0), gyro_M=Mg,
                                                start=(D(10.0), start_tilt))
    rep = stack.calibration_report()
    g = rep["gyro_sensitivity"]
    assert rep["applied"] and g["applied"] and g["rank"] == 3 and g["moves"] == 7
    E = np.array([[g["scale_error"][i] if i == j else g["cross_axis"][i][j] for j in range(3)] for i in range(3)])
    np.testing.assert_allclose(E, Mg - np.eye(3), atol=1e-3)
    w = np.radians([[30.0, -80.0, 150.0]])
    np.testing.assert_allclose(stack._gyro_fix.apply(gyro_bias + w @ Mg.T), gyro_bias + w, atol=D(0.2))
    assert stack.estimator.gyro_correction is stack._gyro_fix   # the filter corrects with it (after its rail test)


def test_a_rocking_base_refuses_the_gyro_fit_too():
    """0.1 deg of roll at 0.2 Hz (the quay above): the sweep is refused, and with it the gyro's correction."""
    b, M = a_unit(seed=8)
    w = 2 * math.pi * 0.2
    stack, _, _ = _run_stack_on_a_perfect_plant(b, M, np.zeros(3), lambda t: (D(0.1) * math.sin(w * t), 0.0, 0.0),
                                                roll_rate=lambda t: D(0.1) * w * math.cos(w * t), gyro_M=a_gyro_unit())
    assert stack.calibration_report()["applied"] is False and stack._gyro_fix is None


def test_the_filter_corrects_the_gyro_after_its_saturation_test_on_the_raw_registers():
    """A unit reading 2 % low on X_s: a raw 247 deg/s (inside the +-250 deg/s rail) is corrected to 252 deg/s and must
    still be used (the rail is the raw register's); a raw sample at the rail is still rejected; and with the
    accelerometer out of the loop (k_p = k_i = 0) the filter turns by the corrected rate, not the raw one."""
    from controllers.estimation.quaternion import QuaternionAttitude, QuaternionSettings
    M = np.diag([0.98, 1.0, 1.0])
    corr = GyroCorrection.from_arrays(np.linalg.inv(M), np.zeros(3))
    f = QuaternionAttitude(QuaternionSettings(k_p_1_s=0.0, k_i_1_s2=0.0))
    f.start_calibrated(np.eye(3), np.zeros(3), None, corr)
    t = np.arange(1, 101) * 0.002
    g = np.tile([D(247.0), 0.0, 0.0], (100, 1))                # X_s up: a turn about the camera's vertical
    a = np.tile([G, 0.0, 0.0], (100, 1))
    assert f.update(ImuChunk(t, g, a)) == 100 and f.rejected_samples == 0
    yaw = f.euler_rpy_rad()[2]
    assert abs(yaw) == pytest.approx(D(247.0) / 0.98 * 0.2, rel=1e-6)  # 0.2 s at the corrected rate
    rail = np.tile([D(250.0), 0.0, 0.0], (5, 1))
    assert f.update(ImuChunk(0.2 + np.arange(1, 6) * 0.002, rail, a[:5])) == 0


def test_the_gyro_fit_is_refused_for_too_few_moves_missing_axes_a_residual_or_an_implausible_term():
    from controllers.calibration.sweep import PowerOnCalibration, _Move
    cal = PowerOnCalibration(SweepSettings(), {"pan": PAN, "tilt": TILT}, 0.05, 0.008)
    Mg = a_gyro_unit()

    def moves(K, M=Mg, noise=None):
        out = []
        for i, k in enumerate(np.asarray(K, dtype=float)):
            m = _Move((0.0, 0.0), M @ k + (0.0 if noise is None else noise[i]), 1.0, k.copy())
            out.append(m)
        return out
    K = np.array([[0.0, 1.0, 0.0], [0.0, -0.7, 0.0], [3.0, 0.0, 0.3], [-0.8, 0.0, -3.0], [0.0, 0.5, 0.0]])
    cal.moves = moves(K)
    f, why = cal._fit_gyro(np.zeros(3))
    assert why is None and np.allclose(f.matrix, Mg, atol=1e-12)
    cal.moves = moves(K)[:2]
    assert "2 valid moves" in cal._fit_gyro(np.zeros(3))[1]
    cal.moves = moves(K)
    cal.moves[2].valid = False                                   # a lost sample in a pan move: X and Z not both seen
    assert "of 3 gyro axes" in cal._fit_gyro(np.zeros(3))[1]
    cal.moves = moves(K, noise=np.outer([1, -1, 1, -1, 1], [0.0, D(2.0), 0.0]))   # the base moved in the tilt moves
    assert "residual" in cal._fit_gyro(np.zeros(3))[1]
    bumped = Mg.copy()
    bumped[2, 0] += 0.08                                          # a pan move disturbed: unseen by the residual
    cal.moves = moves(K, M=bumped)
    f, why = cal._fit_gyro(np.zeros(3))
    assert f.residual_rms_rad < 1e-9 and "sensitivity term" in why
