"""Each fault kind does what it says on the signal it touches (twin/faults/catalogue.py, inject.py).

The expectations come from the datasheets and closed forms (the 1024-byte FIFO, the 16-bit registers, the 14-bit
encoder word, the slam's Gaussian and the turn's minimum-jerk profile), never from the injector's own output.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.core.interface import EncoderReading, ImuChunk
from controllers.core.validation import ParameterError
from scenarios.loader import ScenarioError, parse
from scenarios.motion.faults import slam_down_m, turn_yaw_rad
from twin.faults import fault_from_table, fault_kinds, make_fault
from twin.faults.inject import FaultInjector, with_base_faults
from twin.sensors.imu import Mpu6050Params, Mpu6050Unit

DEG = math.pi / 180.0
H_IMU = 0.002          # the MPU-6050's 500 Hz output (thesis sec. 8.4)
TICK = 0.05            # the 20 Hz MCPU tick
P = Mpu6050Params()


def _injector(*faults, unit=None, seed=0):
    return FaultInjector(faults, seed, imu_params=P, imu_unit=unit or Mpu6050Unit(), physics_dt_s=0.001)


def _chunk(i: int, gyro=(0.01, -0.02, 0.03), accel=(9.81, 0.1, -0.2), noise=True) -> ImuChunk:
    """The 25 samples of tick i (sample times i*0.05 - 0.05 + k*0.002), values on the register grid."""
    t = (i - 1) * TICK + H_IMU * np.arange(25)
    rng = np.random.default_rng(i)
    g = np.tile(gyro, (25, 1)) + (rng.normal(0, 0.002, (25, 3)) if noise else 0.0)
    a = np.tile(accel, (25, 1)) + (rng.normal(0, 0.02, (25, 3)) if noise else 0.0)
    q = lambda x, lsb: np.rint(x / lsb) * lsb  # noqa: E731
    return ImuChunk(t, q(g, P.gyro_lsb_rad_s), q(a, P.accel_lsb_m_s2))


def test_the_catalogue_has_every_kind_of_the_issue():
    assert set(fault_kinds()) == {
        "imu_fifo_overflow", "imu_chunk_drop", "imu_stuck", "imu_bias_step", "imu_temperature_ramp",
        "imu_gyro_shock", "imu_accel_shock", "encoder_spike", "encoder_stuck", "encoder_missing",
        "drive_obstruction", "drive_reset", "i2c_command_lost", "i2c_latency_jitter", "tick_overrun",
        "mcpu_restart", "base_slam", "base_fast_turn"}
    for k in fault_kinds():
        f = make_fault(k)
        assert f.kind == k and f.duration_s > 0 and f.end_s == f.start_s + f.duration_s


def test_fifo_overflow_loses_exactly_the_samples_beyond_1024_bytes():
    """Stalled reads from 0.1 s for 0.3 s: the ticks at 0.10 ... 0.35 s read nothing; at 0.40 s the FIFO holds
    the newest 1024 // 12 = 85 frames (12 bytes per gyro + accel frame, RM-MPU-6000A reg. 116) of the 7 x 25."""
    inj = _injector(make_fault("imu_fifo_overflow", start_s=0.1, duration_s=0.3))
    produced, out = [], {}
    for i in range(1, 10):
        c = _chunk(i)
        produced.append(c.t_s)
        out[i] = inj.imu(c, i * TICK)
    for i in range(2, 8):
        assert len(out[i]) == 0, i
    pushed = np.concatenate(produced[1:8])            # ticks 2..8 (0.10 .. 0.40 s) went into the FIFO
    assert pushed.size == 175
    assert len(out[8]) == 1024 // 12
    np.testing.assert_array_equal(out[8].t_s, pushed[-85:])
    assert inj.samples_lost == 175 - 85
    assert len(out[9]) == 25                           # reads every tick again


@pytest.mark.parametrize("mode", ["drop", "late"])
def test_chunk_drop_loses_or_delays_one_tick(mode):
    inj = _injector(make_fault("imu_chunk_drop", start_s=0.1, mode=mode))
    c2, c3 = _chunk(2), _chunk(3)
    assert len(inj.imu(_chunk(1), 0.05)) == 25
    assert len(inj.imu(c2, 0.10)) == 0
    o3 = inj.imu(c3, 0.15)
    if mode == "drop":
        np.testing.assert_array_equal(o3.t_s, c3.t_s)
        assert inj.samples_lost == 25
    else:
        np.testing.assert_array_equal(o3.t_s, np.concatenate((c2.t_s, c3.t_s)))
        np.testing.assert_array_equal(o3.gyro_rad_s[:25], c2.gyro_rad_s)


def test_stuck_holds_the_last_sample_before_the_window_or_reads_zero():
    f = make_fault("imu_stuck", start_s=0.1 + 10 * H_IMU, duration_s=0.02)   # samples 10 .. 19 of tick 3
    inj = _injector(f)
    inj.imu(_chunk(1), 0.05)
    inj.imu(_chunk(2), 0.10)
    c = _chunk(3)
    o = inj.imu(c, 0.15)
    m = (c.t_s >= f.start_s - 1e-12) & (c.t_s < f.end_s - 1e-12)
    assert m.sum() == 10
    i0 = int(np.argmax(m))
    np.testing.assert_array_equal(o.gyro_rad_s[m], np.tile(c.gyro_rad_s[i0 - 1], (10, 1)))
    np.testing.assert_array_equal(o.accel_m_s2[m], np.tile(c.accel_m_s2[i0 - 1], (10, 1)))
    np.testing.assert_array_equal(o.gyro_rad_s[~m], c.gyro_rad_s[~m])
    z = _injector(make_fault("imu_stuck", start_s=0.1, duration_s=0.05, mode="zero")).imu(_chunk(3), 0.15)
    assert not z.gyro_rad_s.any() and not z.accel_m_s2.any()


def test_bias_step_adds_the_bias_within_half_an_lsb():
    b = (1.0 * DEG, -2.0 * DEG, 0.5 * DEG)
    inj = _injector(make_fault("imu_bias_step", start_s=0.1, duration_s=0.05, gyro_bias_rad_s=b))
    c = _chunk(3)
    o = inj.imu(c, 0.15)
    assert np.abs(o.gyro_rad_s - c.gyro_rad_s - np.array(b)).max() <= 0.5 * P.gyro_lsb_rad_s + 1e-15
    np.testing.assert_array_equal(o.accel_m_s2, c.accel_m_s2)


def test_gyro_shock_rails_the_registers_at_full_scale():
    inj = _injector(make_fault("imu_gyro_shock", start_s=0.1, duration_s=0.01))
    o = inj.imu(_chunk(3), 0.15)
    hit = o.t_s < 0.11 - 1e-12
    assert hit.sum() == 5                                       # 10 ms at 500 Hz
    fs = 250.0 * DEG                                            # FS_SEL 0: 131 LSB/(deg/s), 32767 counts
    np.testing.assert_allclose(o.gyro_rad_s[hit], 32767 / 131.0 * DEG, rtol=1e-12)
    assert np.abs(o.gyro_rad_s[~hit]).max() < 0.01 * fs


def test_accel_shock_is_a_half_sine_of_the_peak():
    f = make_fault("imu_accel_shock", start_s=0.1, duration_s=0.04, peak_m_s2=3.0 * 9.80665)
    inj = _injector(f)
    c = _chunk(3, noise=False)
    o = inj.imu(c, 0.15)
    d = o.accel_m_s2[:, 0] - c.accel_m_s2[:, 0]
    want = np.where(c.t_s < f.end_s - 1e-12, 3.0 * 9.80665 * np.sin(math.pi * (c.t_s - 0.1) / 0.04), 0.0)
    assert np.abs(d - want).max() <= 0.5 * P.accel_lsb_m_s2 + 1e-12
    assert d.max() == pytest.approx(3.0 * 9.80665, abs=P.accel_lsb_m_s2)   # the middle sample, 20 ms in


def test_temperature_ramp_is_a_triangle_through_the_units_tempco():
    tc = (0.02 * DEG, -0.01 * DEG, 0.03 * DEG)
    unit = Mpu6050Unit(gyro_bias_tempco_rad_s_per_c=tc)
    f = make_fault("imu_temperature_ramp", start_s=0.0, duration_s=0.096, rate_c_per_s=50.0)
    inj = _injector(f, unit=unit)
    for i in (1, 2):                                                 # rising half, then falling half and after
        c = _chunk(i, noise=False)
        o = inj.imu(c, i * TICK)
        d_t = 50.0 * np.clip(np.minimum(c.t_s, 0.096 - c.t_s), 0.0, None)   # deg C above the start: a triangle
        want = d_t[:, None] * np.array(tc)
        assert np.abs(o.gyro_rad_s - c.gyro_rad_s - want).max() <= 0.5 * P.gyro_lsb_rad_s + 1e-15


def test_a_late_tick_and_jitter_never_reorder_the_commands():
    """I2C is serial: a message never overtakes the one before (a 45 ms late tick plus 20 ms of jitter would)."""
    for seed in range(30):                                 # the jitter differs by seed: some would overtake
        inj = _injector(make_fault("tick_overrun", start_s=0.1, mode="late", late_s=0.045),
                        make_fault("i2c_latency_jitter", start_s=0.0, duration_s=1.0, max_extra_s=0.02), seed=seed)
        arrivals = [k * 50 + 8 + inj.command_delay_steps(k * TICK, k * 50, 8)["pan"] for k in range(0, 8)]
        assert np.all(np.diff(arrivals) >= 0), seed
        assert arrivals[2] >= 100 + 8 + 45                                     # the late one


def test_encoder_spike_is_the_flipped_bit_and_wraps_pan():
    f = make_fault("encoder_spike", start_s=0.1, axis="both")
    inj = _injector(f)
    step = 2 * math.pi / 2 ** 14
    r = EncoderReading(pan_rad=3.0, tilt_rad=-0.1, t_s=0.1)
    o = inj.encoders(r, 0.1)
    assert o.tilt_rad - r.tilt_rad == pytest.approx(2 ** 10 * step, abs=1e-12)   # bit 10 of the 14-bit word
    assert o.pan_rad == pytest.approx(3.0 + 2 ** 10 * step - 2 * math.pi, abs=1e-12)   # wrapped to [-pi, pi)
    assert inj.encoders(r, 0.15) is r                                             # one tick only


def test_encoder_stuck_and_missing():
    inj = _injector(make_fault("encoder_stuck", start_s=0.1, duration_s=0.1, axis="pan"),
                    make_fault("encoder_missing", start_s=0.3, duration_s=0.05, axis="tilt"))
    a = inj.encoders(EncoderReading(0.5, 0.1, 0.1), 0.1)
    b = inj.encoders(EncoderReading(0.6, 0.2, 0.15), 0.15)
    assert (a.pan_rad, b.pan_rad, b.tilt_rad) == (0.5, 0.5, 0.2)
    c = inj.encoders(EncoderReading(0.7, 0.3, 0.3), 0.3)
    assert c.pan_rad == 0.7 and math.isnan(c.tilt_rad)


def test_command_faults_lose_or_delay_in_order():
    inj = _injector(make_fault("i2c_command_lost", start_s=0.1, duration_s=0.1),
                    make_fault("i2c_latency_jitter", start_s=0.3, duration_s=1.0, max_extra_s=0.02),
                    make_fault("drive_reset", start_s=1.5, duration_s=0.1, axis="tilt"))
    assert inj.command_delay_steps(0.05, 50, 8) == {"pan": 0, "tilt": 0}
    assert inj.command_delay_steps(0.1, 100, 8) == {"pan": None, "tilt": None}
    arrivals = []
    for k in range(6, 26):
        d = inj.command_delay_steps(k * TICK, k * 50, 8)
        assert 0 <= d["pan"] <= 20 and d["pan"] == d["tilt"]                   # <= 20 ms at 1 ms steps
        arrivals.append(k * 50 + 8 + d["pan"])
    assert np.all(np.diff(arrivals) >= 0)
    assert len({a - k * 50 for a, k in zip(arrivals, range(6, 26))}) > 3         # it does jitter
    assert inj.command_delay_steps(1.5, 1500, 8) == {"pan": 0, "tilt": None}


def test_drive_reset_stops_the_ramp_where_the_rotor_is():
    from twin.drives.stepper import AxisDrive
    from twin.plant.params import DriveParams
    dr = AxisDrive(DriveParams().pan, 6.0, 0.001, 8)
    dr.command(0, 0.5)
    x0, _ = dr.plan(0, 300)
    before = (dr.ramp.x * 6.0 + dr.rotor_offset_rad)
    dr.reset_ramp()
    x1, v1 = dr.plan(300, 50)
    q = dr.microstep_rad
    assert dr.ramp.x == 0.0 and dr.ramp.v == 0.0 and not v1.any()
    assert abs(x1[0] - before) <= q / 2 + 1e-12 and np.ptp(x1) == 0.0             # frozen at the rotor's step
    assert x1[0] - x0[-1] < 0.5 * 6.0 * 0.001 + q                                # no jump


def test_slam_and_turn_closed_forms_by_finite_differences():
    t = np.linspace(9.9, 10.2, 30001)
    h = t[1] - t[0]
    x, xd, xdd = slam_down_m(t, 10.0, 0.12, 3.0 * 9.80665)
    np.testing.assert_allclose(np.gradient(x, h), xd, atol=1e-5)      # (the 2e-8 cut at +-6 s shows at 1e-6)
    np.testing.assert_allclose(np.gradient(xd, h), xdd, atol=1e-3 * 9.80665)
    assert (-xdd).max() == pytest.approx(3.0 * 9.80665, rel=1e-6)              # upward, at the middle
    up = -xdd > 0                                                              # the main lobe: |tau| < s = d/12
    assert t[up].min() == pytest.approx(10.06 - 0.01, abs=2 * h) and t[up].max() == pytest.approx(10.07, abs=2 * h)
    assert t[int(np.argmax(-xdd))] == pytest.approx(10.06, abs=2 * h)
    assert x.max() > 0 and x.min() >= 0                                        # the base drops, then comes back
    assert abs(x[-1]) < 1e-12 and abs(xd[-1]) < 1e-12                          # back to the sea's motion
    f = make_fault("base_fast_turn", start_s=10.0)
    t = np.linspace(9.9, 11.2, 130001)
    y, yd, ydd = turn_yaw_rad(t, 10.0, f.duration_s, f.turn_rad)
    rate = np.gradient(y, t[1] - t[0])                                         # finite differences of the yaw
    assert rate.max() == pytest.approx(300.0 * DEG, rel=1e-6)                  # beyond the gyro's 250 deg/s
    np.testing.assert_allclose(np.gradient(yd, t[1] - t[0]), ydd, atol=1e-3)
    assert y[-1] == pytest.approx(300.0 * DEG * 1.0 / 1.875)                   # 160 deg, and it stays turned


def test_base_slam_on_the_twin_peaks_at_its_acceleration():
    """Finite differences of the true base motion (200 Hz truth) against the same differences of the closed form
    at the same times: the base servo reproduces the slam (a 3 g kick, ~20 ms main lobe)."""
    from controllers.core.interface import HoldController
    from scenarios.motion.base import StillBase
    from twin.loop.twin import Twin, TwinConfig
    f = make_fault("base_slam", start_s=0.5)
    base = with_base_faults(StillBase(), [f])
    tw = Twin(TwinConfig(), base, seed=0, faults=[f])
    rec = tw.run(HoldController(), 1.0)
    t, z = rec.fine["t_s"], rec.fine["base_pos_world_m"][:, 2]          # world z is up
    h = 0.005
    a_up = (z[2:] - 2 * z[1:-1] + z[:-2]) / h ** 2
    x, _, _ = slam_down_m(t, f.start_s, f.duration_s, f.peak_m_s2)
    a_nominal = -(x[2:] - 2 * x[1:-1] + x[:-2]) / h ** 2
    assert a_nominal.max() == pytest.approx(3.0 * 9.80665, rel=0.07)     # 5 ms sampling of a 10 ms sigma
    # the base servo (25 Hz, twin/plant/model.py) and its 5 ms reference nodes round the 10 ms kick off: measured
    # 26.0 against 27.7 m/s^2 (6 % low)
    assert a_up.max() == pytest.approx(a_nominal.max(), rel=0.10)
    assert abs(t[1 + int(np.argmax(a_up))] - (f.start_s + f.duration_s / 2)) <= h
    assert rec.ticks["fault_base_slam"].sum() == 3                        # the ticks at 0.50, 0.55, 0.60 s


def test_toml_tables_in_user_units_and_errors_name_the_entry_and_key():
    f = fault_from_table({"kind": "encoder_spike", "start_s": 3.0, "magnitude_deg": 11.25, "axis": "pan"})
    assert f.magnitude_rad == pytest.approx(11.25 * DEG) and f.start_s == 3.0
    g = fault_from_table({"kind": "imu_accel_shock", "peak_g": 2.0})
    assert g.peak_m_s2 == pytest.approx(2.0 * 9.80665)
    s = parse({"faults": [{"kind": "tick_overrun", "start_s": 1.0},
                          {"kind": "imu_bias_step", "gyro_bias_dps": [0.1, 0.2, 0.3]}]}, "x", "x.toml")
    assert [f.kind for f in s.faults] == ["tick_overrun", "imu_bias_step"]
    assert s.faults[1].gyro_bias_rad_s == pytest.approx((0.1 * DEG, 0.2 * DEG, 0.3 * DEG))
    with pytest.raises(ScenarioError, match=r"x.toml: \[\[faults\]\] #1 \(encoder_spike\): magnitude_deg = 400"):
        parse({"faults": [{"kind": "tick_overrun"}, {"kind": "encoder_spike", "magnitude_deg": 400}]}, "x", "x.toml")
    with pytest.raises(ScenarioError, match=r"#0 \(drive_reset\): unknown key 'torque_nm'"):
        parse({"faults": [{"kind": "drive_reset", "torque_nm": 1.0}]}, "x", "x.toml")
    with pytest.raises(ScenarioError, match=r"#0: kind = 'imu_melts' is not allowed"):
        parse({"faults": [{"kind": "imu_melts"}]}, "x", "x.toml")
    with pytest.raises(ScenarioError, match=r"#0 start_s = 'soon' is not allowed"):
        parse({"faults": [{"kind": "tick_overrun", "start_s": "soon"}]}, "x", "x.toml")
    with pytest.raises(ParameterError, match="duration_s = 0"):
        make_fault("imu_stuck", duration_s=0)


def test_a_settled_turn_is_the_turned_boat_from_the_start_and_never_active():
    """The campaign's reference for base_fast_turn (twin/faults/campaign.py): the same base with the turn made before
    t = 0, so that after the fault the faulted and the reference base move identically (the heading offset, the
    sea's motion); the settled fault is never active and is a TOML key like any other."""
    from scenarios.motion.base import StillBase
    from scenarios.motion.boat import BoatMotion
    from scenarios.loader import load
    f = make_fault("base_fast_turn", start_s=3.0)
    ref = load("boat")
    ref = f.settled_reference(ref)
    (g,) = ref.faults
    # the camera built on its target: pan + the boat's new heading = the old pan (0 on the boat)
    assert math.remainder(ref.initial_pan_rad + f.turn_rad, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert g.settled and not f.settled and g.turn_rad == f.turn_rad
    assert not any(g.active(t) for t in np.arange(0.0, 6.0, 0.05)) and f.active(3.5)
    t = np.linspace(0.0, 10.0, 1001)
    still = with_base_faults(StillBase(), [g]).sample(t)
    np.testing.assert_allclose(still.euler_rad[:, 2], f.turn_rad, atol=1e-15)
    np.testing.assert_allclose(still.euler_rate_rad_s, 0.0, atol=1e-15)
    sea = BoatMotion()
    turned, settled = with_base_faults(sea, [f]).sample(t), with_base_faults(sea, [g]).sample(t)
    after = t >= f.end_s
    for name in ("pos_ned_m", "vel_ned_m_s", "acc_ned_m_s2", "euler_rad", "euler_rate_rad_s", "euler_acc_rad_s2"):
        np.testing.assert_allclose(getattr(turned, name)[after], getattr(settled, name)[after], atol=1e-12)
    assert fault_from_table({"kind": "base_fast_turn", "settled": True}).settled
    with pytest.raises(ParameterError, match="settled"):
        make_fault("base_fast_turn", settled=1)
