"""controllers/pointing/pan_goal.py against closed forms: pan* where it is well-conditioned, a hold in the keyhole,
and a trajectory that respects its acceleration and rate limits (discrete second differences) without overshoot."""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.core.validation import ParameterError
from controllers.pointing.pan_goal import PanGoal, PanGoalSettings

T = 0.05


def _axis(pan, tilt):
    return np.array([math.cos(tilt) * math.cos(pan), math.cos(tilt) * math.sin(pan), -math.sin(tilt)])


def test_far_from_the_pan_axis_the_goal_is_pan_star_and_its_rate():
    g = PanGoal(PanGoalSettings(), T, 20.0, 12.0)
    w = 0.4  # rad/s of pan*, well inside the limits
    for k in range(40):
        t = k * T
        goal, rate = g.step(_axis(w * (t - 1e-3), 0.0), _axis(w * t, 0.0), _axis(w * (t + 1e-3), 0.0), 1e-3,
                            w * t, w)
        assert goal == pytest.approx(w * t, abs=1e-12)
        assert rate == pytest.approx(w, rel=1e-6)
    assert not g.in_keyhole


def test_in_the_keyhole_pan_holds():
    g = PanGoal(PanGoalSettings(), T, 20.0, 12.0)
    tilt = -math.pi / 2 + math.radians(1.0)  # 1 deg from the pan axis: inside the 2 deg cone
    goals = [g.step(_axis(p, tilt), _axis(p, tilt), _axis(p, tilt), 1e-3, 0.3, 0.0)[0] for p in np.linspace(0, 3, 10)]
    assert g.in_keyhole
    assert goals == [0.3] * 10
    # leaving needs the hysteresis: at 2.2 deg still in, at 2.6 deg out
    g.step(*[_axis(1.0, -math.pi / 2 + math.radians(2.2))] * 3, 1e-3, 0.3, 0.0)
    assert g.in_keyhole
    g.step(*[_axis(1.0, -math.pi / 2 + math.radians(2.6))] * 3, 1e-3, 0.3, 0.0)
    assert not g.in_keyhole


def test_near_the_pan_axis_a_half_turn_respects_the_limits_and_does_not_overshoot():
    s = PanGoalSettings()
    amax = 20.0
    g = PanGoal(s, T, amax, 12.0)
    tilt = -math.pi / 2 + math.radians(10.0)  # 10 deg from the pan axis: inside the 30 deg filter cone
    target = math.pi - 0.01                    # pan* jumps to (almost) the opposite side
    x = [0.0]
    for _ in range(80):
        goal, _ = g.step(*[_axis(target, tilt)] * 3, 1e-3, x[-1], 0.0)
        x.append(goal)
    x = np.array(x)
    v = np.diff(x) / T
    a = np.diff(v) / T
    lim = s.accel_fraction * amax
    assert np.all(np.abs(a) <= lim * (1 + 1e-9)), np.abs(a).max()
    assert np.all(np.abs(v) <= s.rate_limit_rad_s + 1e-9)
    assert np.all(np.diff(x) >= -1e-12) and x.max() <= target + 1e-9      # monotone, no overshoot
    assert x[-1] == pytest.approx(target, abs=1e-6)
    # the time-optimal half turn under the rate and acceleration limits (accelerate to vmax, cruise, brake):
    # t = vmax / a + d / vmax (1.13 s); the discrete law (a tick of lag, a braking law that stops within the
    # remaining distance, measured 5.4 ticks late) arrives within 1 mrad no more than 6 ticks later, and stays
    vmax = s.rate_limit_rad_s
    t_opt = vmax / lim + target / vmax
    near = np.abs(x - target) < 1e-3
    t_reach = T * int(np.argmax(near))
    assert 0 < t_reach <= t_opt + 6 * T, (t_reach, t_opt)
    assert near[int(round(t_reach / T)):].all()


def test_settings_validate():
    with pytest.raises(ParameterError, match="accel_fraction"):
        PanGoalSettings(accel_fraction=1.5)
    with pytest.raises(ParameterError, match="rate_limit_rad_s"):
        PanGoalSettings(rate_limit_rad_s=0.0)
