"""The whole fault catalogue x predictive / thesis-ff on a short boat (issue 13's target), by seed. Slow: 2 x 19
runs of 10-15 s in 2 processes (~40 s on two free cores). The default boat's tables: docs/faults.md.

Target: every fault recovered within 2 s after it ends (LOS error back within 2x the fault-free run's RMS), no NaN
anywhere, slews bounded (thesis-ff: its 200 deg/s limit; predictive: the camera's own rate inside the gyro's range,
so its joint may follow a base that turns faster), no lost steps except under the stall. The misses are marked
xfail(strict) with their physical reason, so that a fix shows up as an XPASS."""
from __future__ import annotations

import pytest

from twin.faults.campaign import RECOVERY_WINDOW_S, run_campaign
from twin.faults.catalogue import fault_kinds

pytestmark = pytest.mark.slow
#: the boat of scenarios/boat.toml with a 2.5 s still start and a 2 s fade-in (the faults at 6.5 s)
SHORT_BOAT = """duration_s = 12.0
[base]
kind = "boat"
start_still_s = 2.5
fade_in_s = 2.0
sea_state = 4
wave_heading_deg = 90.0
[mount]
lever_arm_frd_m = [1.0, 0.0, -3.0]
[desired]
pitch_deg = -5.0
"""

#: (controller, kind) -> why it does not meet the target (docs/faults.md)
KNOWN_MISSES = {
    ("predictive", "imu_bias_step"): "the bias' integral stays: heading has no reference (eq. 4.29) and the "
                                     "quaternion filter's tilt correction is slow by design (k_p 0.01 1/s)",
    # with the power-on self-calibration the fault-free LOS error is 0.024 deg RMS, so "recovered" means back
    # within 0.047 deg: these two leave a ~0.1-0.2 deg attitude error that the slow accelerometer correction
    # (tau = 1/k_p = 100 s, chosen against the boat's sway) does not remove within 2 s
    ("predictive", "mcpu_restart"): "the 0.2 s outage's gyro integral is lost (the retained attitude is one tick "
                                    "old): 0.1 deg roll/pitch/yaw error after the warm start, decaying with 100 s",
    ("predictive", "imu_temperature_ramp"): "the bias drift of the ramp is integrated into 0.14 deg pitch and 0.2 "
                                            "deg heading error; heading has no reference, pitch decays with 100 s",
    ("thesis-ff", "base_fast_turn"): "the 200 deg/s joint slew limit cannot follow a 300 deg/s turn; the camera "
                                     "spins at ~100 deg/s with ~3 g centripetal on the mast and the Kalman's tilt "
                                     "error decays with 4.4 s",
}
_cache: dict[str, list[dict]] = {}


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    p = tmp_path_factory.mktemp("matrix") / "short-boat.toml"
    p.write_text(SHORT_BOAT)
    return str(p)


def _rows(scenario: str, controller: str) -> dict[str, dict]:
    if controller not in _cache:
        _cache[controller] = run_campaign(scenario, controller, seed=0, jobs=2)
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
