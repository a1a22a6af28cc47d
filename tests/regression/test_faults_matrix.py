"""The whole fault catalogue x predictive / thesis-ff on a short boat (issue 13's target), by seed. Slow: 2 x 19
runs of 10-15 s in 2 processes (~40 s on two free cores). The default boat's tables: docs/faults.md.

Target: every fault recovered within 2 s after it ends (LOS error back within 2x the fault-free run's RMS), no NaN
anywhere, slews bounded (thesis-ff: its 200 deg/s limit; predictive: the camera's own rate inside the gyro's range,
so its joint may follow a base that turns faster), no lost steps except under the stall. The misses are marked
xfail(strict) with their physical reason, so that a fix shows up as an XPASS. Each controller flags every fault
that shows in what its MCPU reads (the kind's DETECTED_BY signals), except those listed in NOT_DETECTED."""
from __future__ import annotations

import pytest

from twin.faults.campaign import RECOVERY_WINDOW_S, run_campaign
from twin.faults.catalogue import fault_class, fault_kinds
from twin.faults.thermal import thermal_calibration

pytestmark = pytest.mark.slow
#: (controller, kind) -> why it does not meet the target (docs/faults.md, "Limits")
KNOWN_MISSES = {
    ("predictive", "imu_bias_step"): "the bias' integral stays: heading has no reference (eq. 4.29), and on this "
                                     "boat the accelerometer's gravity direction errs by 0.8 deg RMS even over 2 s "
                                     "(lever-arm and sway accelerations), 20x the 0.05 deg the recovery needs",
}
#: (controller, kind) whose DETECTED_BY signals stay silent, and why (kinds with no DETECTED_BY are not asked)
NOT_DETECTED = {
    ("predictive", "base_fast_turn"): "its slew bounds keep the camera inside the gyro's range: nothing saturates",
    ("thesis-ff", "base_fast_turn"): "its 200 deg/s limit keeps the camera's rate at ~100 deg/s: nothing saturates",
    ("thesis-ff", "drive_reset"): "its prediction (last reading + commanded rate) errs by more than the 0.1 s stop",
    ("thesis-ff", "i2c_command_lost"): "likewise: the chips keep the last rate, close to the commanded ones",
}
#: the predictive camera as shipped: its unit's gyro temperature coefficient from the factory's thermal calibration
#: (twin/faults/thermal.py: a still temperature sweep of the same unit, fitted from its readings)
_cache: dict[str, list[dict]] = {}


@pytest.fixture(scope="module")
def scenario(short_boat):
    return short_boat                    # tests/conftest.py SHORT_BOAT_TOML


def _rows(scenario: str, controller: str) -> dict[str, dict]:
    if controller not in _cache:
        overrides = {}
        if controller == "predictive":
            overrides = {"controller.predictive.gyro_tempco_sensor_rad_s_per_c": list(thermal_calibration(seed=0))}
        _cache[controller] = run_campaign(scenario, controller, seed=0, jobs=2, overrides=overrides)
    return {r["kind"]: r for r in _cache[controller]}


@pytest.mark.parametrize("kind", fault_kinds())
@pytest.mark.parametrize("controller", ["predictive", "thesis-ff"])
def test_every_fault_is_survived(scenario, controller, kind, request):
    why = KNOWN_MISSES.get((controller, kind))
    if why:
        request.applymarker(pytest.mark.xfail(reason=why, strict=True))
    r = _rows(scenario, controller)[kind]
    assert not r.get("error"), r
    assert r["finite"], r["nonfinite_signals"]
    if controller == "thesis-ff":
        assert r["max_cmd_dps"] <= 200.0 + 1e-9
    if kind != "drive_obstruction":
        assert r["lost_steps"] == 0
    assert r["recovery_s"] is not None and r["recovery_s"] <= RECOVERY_WINDOW_S, r


@pytest.mark.parametrize("kind", [k for k in fault_kinds() if fault_class(k).DETECTED_BY])
@pytest.mark.parametrize("controller", ["predictive", "thesis-ff"])
def test_every_fault_the_mcpu_can_see_is_flagged(scenario, controller, kind):
    r = _rows(scenario, controller)[kind]
    if (controller, kind) in NOT_DETECTED:
        assert not r["detected"], f"now detected: remove it from NOT_DETECTED ({r})"
    else:
        assert r["detected"] and not r["false_alarm_signals"], r
