"""controllers/eis: the crop against closed forms (pure rotations of known rate, a ramp into the margin), the crop
geometry, the mid-ranging integrator and its hook in thesis-ff."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.core.interface import EncoderReading, ImuChunk
from controllers.core.validation import ParameterError
from controllers.eis import CropGeometry, Eis, EisSettings, MidRanging, MidRangingSettings
from controllers.estimation.attitude import YawSettings
from controllers.estimation.quaternion import QuaternionSettings

G = 9.81
H = 0.002     # 500 Hz


def _gyro_only(**kw) -> EisSettings:
    """No DLPF delay, no centring, a gyro-only filter (k_p = k_i = 0) without the still calibration."""
    att = QuaternionSettings(k_p_1_s=0.0, k_i_1_s2=0.0, calibration=YawSettings(calibration_s=0.0))
    return EisSettings(**{"gyro_delay_s": 0.0, "centering_tau_s": 0.0, "attitude": att, **kw})


def _imu(axis: int, rate_rad_s: float, t_end_s: float) -> ImuChunk:
    """A level camera at rest until t = H, then turning at a constant rate about FRD axis ``axis`` (0 = optical
    axis: roll, 2 = down: yaw) from angle 0 at t = H. Sensor frame: (X_s, Y_s, Z_s) = (-z_b, y_b, x_b)."""
    t = np.arange(1, int(round(t_end_s / H)) + 1) * H
    w_b = np.zeros((t.size, 3))
    w_b[1:, axis] = rate_rad_s                      # sample k's rate acts over (t_k - H, t_k]: 0 before t = H
    gyro = np.column_stack((-w_b[:, 2], w_b[:, 1], w_b[:, 0]))
    ang = rate_rad_s * (t - H)
    if axis == 0:      # rolling about the optical axis: specific force (up) seen in the rolled body
        f_b = np.column_stack((np.zeros(t.size), -G * np.sin(ang), -G * np.cos(ang)))
    else:
        f_b = np.tile([0.0, 0.0, -G], (t.size, 1))
    accel = np.column_stack((-f_b[:, 2], f_b[:, 1], f_b[:, 0]))
    return ImuChunk(t, gyro, accel)


def _run(eis: Eis, imu: ImuChunk, frames: np.ndarray):
    return [eis.update(float(tk), imu if k == 0 else None) for k, tk in enumerate(frames)]


@pytest.mark.parametrize("extrapolate", [True, False])
def test_pure_yaw_the_crop_follows_the_target_exactly_up_to_the_latency(extrapolate):
    w = 0.002                                          # rad/s: stays inside the tele margin for 0.5 s
    # the gyro's samples are 4.8 ms late (its DLPF): the truth started turning at H - delay
    s = _gyro_only(extrapolate=extrapolate, gyro_latency_s=0.005, gyro_delay_s=0.0048)
    eis = Eis(s)
    frames = s.frame_time_s(np.arange(1, 15))
    crops = _run(eis, _imu(2, w, 1.0), frames)
    f = s.focal_px("tele")
    for c, tk in zip(crops, frames):
        # the newest sample the frame may use, and the angle the EIS has (held, or extrapolated to t_k)
        t_n = math.floor((tk - s.gyro_latency_s) / H + 1e-9) * H
        yaw = w * (tk - H + s.gyro_delay_s) if extrapolate else w * (t_n - H)
        # camera yawed right by yaw: the desired (north) axis sits left of the centre by f tan(yaw)
        assert c.shift_px["tele"][0] == pytest.approx(-f * math.tan(yaw), rel=1e-9, abs=1e-9)
        assert c.shift_px["tele"][1] == pytest.approx(0.0, abs=1e-9)
        assert c.roll_rad == pytest.approx(0.0, abs=1e-12)
        assert c.saturated == {"wide": False, "tele": False}
    if not extrapolate:   # the residual of a held attitude is the rate times the age of the sample
        tk = frames[-1]
        t_n = math.floor((tk - s.gyro_latency_s) / H + 1e-9) * H
        truth = -f * math.tan(w * (tk - H + s.gyro_delay_s))
        assert crops[-1].shift_px["tele"][0] - truth == pytest.approx(f * w * (tk - t_n + s.gyro_delay_s), rel=1e-3)


def test_pure_roll_the_crop_rotates_by_the_twist_until_the_largest_roll_that_fits():
    w = math.radians(20.0)                             # rad/s about the optical axis
    s = _gyro_only()
    eis = Eis(s)
    frames = s.frame_time_s(np.arange(1, 25))
    crops = _run(eis, _imu(0, w, 1.0), frames)
    # closed form of the largest rotation with no shift: 768 sin + 432 cos = 540 (1536 x 864 crop, 1080 rows)
    a, b = 0.8 * 960.0, 0.8 * 540.0
    roll_max = math.asin(540.0 / math.hypot(a, b)) - math.atan2(b, a)
    assert eis.geometry.roll_max_rad == pytest.approx(roll_max, abs=1e-12)
    for c, tk in zip(crops, frames):
        roll = w * (tk - H)
        assert c.roll_rad == pytest.approx(min(roll, roll_max), abs=1e-9)
        assert c.saturated["wide"] == (roll > roll_max)
        assert c.shift_px["tele"] == pytest.approx((0.0, 0.0), abs=1e-6)


def test_the_saturation_count_of_a_ramp_into_the_margin():
    w = 0.01                                           # rad/s: tele reaches its 192 px margin after ~0.41 s
    s = _gyro_only(rotate_crop=False)
    eis = Eis(s)
    frames = s.frame_time_s(np.arange(1, 31))
    crops = _run(eis, _imu(2, w, 1.2), frames)
    f, room = s.focal_px("tele"), 0.1 * 1920
    x = f * np.tan(w * (frames - H))
    assert sum(c.saturated["tele"] for c in crops) == int(np.sum(x > room)) > 0
    assert not any(c.saturated["wide"] for c in crops)
    for c, xk in zip(crops, x):
        assert c.margin_used["tele"] == pytest.approx(xk / room, rel=1e-9)
        assert abs(c.shift_px["tele"][0]) == pytest.approx(min(xk, room), rel=1e-9)


def test_crop_geometry_closed_forms():
    g = CropGeometry(1920, 1080, 0.1)
    assert g.required_margin(96.0, 0.0, 0.0) == pytest.approx(96.0 / 1920)          # a pure shift: |x| / W
    assert g.required_margin(0.0, -54.0, 0.0) == pytest.approx(54.0 / 1080)
    # a pure rotation needs exactly the margin whose largest rotation it is
    th = math.radians(6.0)
    m = g.required_margin(0.0, 0.0, th)
    assert CropGeometry(1920, 1080, m).roll_max_rad == pytest.approx(th, abs=1e-9)
    x, y, t, clamped = g.clamp(500.0, 0.0, 0.0)
    assert (x, y, t, clamped) == (pytest.approx(192.0), 0.0, 0.0, True)


def test_centering_returns_the_crop_to_the_centre_with_its_time_constant():
    # a step of the target (yaw at rest after a fast turn): the crop request decays as exp(-t / tau)
    s = _gyro_only(centering_tau_s=0.5)
    eis = Eis(s)
    t = np.arange(1, 1001) * H
    w_b = np.zeros((t.size, 3))
    w_b[50:60, 2] = 0.0005 / (10 * H)                # 0.5 mrad turned in (0.1, 0.12] s, then still
    imu = ImuChunk(t, np.column_stack((-w_b[:, 2], w_b[:, 1], w_b[:, 0])), np.tile([G, 0.0, 0.0], (t.size, 1)))
    frames = s.frame_time_s(np.arange(1, 30))
    crops = _run(eis, imu, frames)
    h = np.array([c.angles_rad[0] for c in crops])
    assert h[:3] == pytest.approx(0.0, abs=1e-15)     # before the turn: target at the centre
    k0 = 3                                           # frame 4 (t = 0.133 s) is the first after the turn
    assert h[k0] == pytest.approx(-0.0005 * math.exp(-1.0 / (s.fps * s.centering_tau_s)), rel=1e-6)
    ratio = h[k0 + 1:] / h[k0:-1]
    assert ratio == pytest.approx(math.exp(-1.0 / (s.fps * s.centering_tau_s)), rel=1e-9)


def test_mid_ranging_integrates_the_crop_offset_and_clamps():
    mr = MidRanging(MidRangingSettings(tau_s=2.0, limit_rad=0.01), period_s=0.05)
    mr.feed(0.004, -0.002)
    for n in range(1, 11):
        pan, tilt = mr.step()
        assert pan == pytest.approx(n * 0.05 / 2.0 * 0.004)
        assert tilt == pytest.approx(n * 0.05 / 2.0 * -0.002)
    for _ in range(1000):
        pan, tilt = mr.step()
    assert (pan, tilt) == (pytest.approx(0.01), pytest.approx(-0.01))
    mr.feed(float("nan"), 0.0)                       # a non-finite input is ignored, never integrated
    assert mr.input_rad == (0.004, -0.002)


def test_mid_ranging_hook_of_thesis_ff_shifts_its_references_by_the_integral():
    from controllers.stacks.feedforward import FeedforwardStack, FeedforwardStackConfig
    stacks = {mr: FeedforwardStack(FeedforwardStackConfig(mid_ranging=mr)) for mr in (False, True)}
    assert stacks[True].mid_ranging and not stacks[False].mid_ranging
    n = 25
    refs = {}
    for mr, st in stacks.items():
        st.eis_feedback(0.002, -0.001)
        rng = np.random.default_rng(0)                 # the same small noise for both (a bit-constant sensor reads
        for i in range(60):                            # as stuck to thesis-ff's guards: controllers/core/health.py)
            t = (i * n + np.arange(1, n + 1)) * H      # 3 s: the 2 s still calibration, then tracking
            imu = ImuChunk(t, 1e-5 * rng.standard_normal((n, 3)),
                           np.tile([G, 0.0, 0.0], (n, 1)) + 1e-4 * rng.standard_normal((n, 3)))
            cmd = st.step(imu, EncoderReading(0.0, 0.0, float(t[-1])), float(t[-1]))
        refs[mr] = (cmd.diagnostics["pan_ref_rad"], cmd.diagnostics["tilt_ref_rad"])
    ticks = stacks[True]._mr.offset_rad[0] / (0.05 / 2.0 * 0.002)      # tracking ticks integrated
    assert ticks > 10
    assert refs[True][0] - refs[False][0] == pytest.approx(ticks * 0.05 / 2.0 * 0.002, rel=1e-9)
    assert refs[True][1] - refs[False][1] == pytest.approx(-ticks * 0.05 / 2.0 * 0.001, rel=1e-9)


@pytest.mark.parametrize("field,value", [("margin_fraction", 0.6), ("fps", 0.0), ("exposure_s", 0.05),
                                         ("rotate_crop", 1), ("centering_tau_s", -1.0), ("width_px", 10)])
def test_settings_refuse_bad_values_naming_the_field(field, value):
    with pytest.raises(ParameterError, match=f"EisSettings.{field} = "):
        EisSettings(**{field: value})
