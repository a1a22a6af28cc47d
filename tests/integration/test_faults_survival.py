"""Survival (issue 13): predictive and thesis-ff recover from faults within 2 s of their end, by seed.

A short boat (sea state 4, beam seas, the default scenario's mount) with a 2.5 s still start and a 2 s fade-in, the
fault 2 s later; recovery is judged against the same run without the fault (twin/faults/campaign.py). The whole
catalogue x both controllers on the default boat is tests/regression/test_faults_matrix.py (slow)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from twin.faults.campaign import RECOVERY_WINDOW_S, run_campaign

#: kinds that broke a controller before its guards (an encoder NaN crashed predictive, a spike made thesis-ff slew
#: at 200 deg/s, a restart re-ran the 2 s still calibration, which never completes at sea)
KINDS = {"predictive": ("encoder_missing", "mcpu_restart"), "thesis-ff": ("encoder_spike", "mcpu_restart")}
SLEW_LIMIT_DPS = 200.0


@pytest.fixture(scope="module")
def scenario(short_boat):
    return short_boat                    # tests/conftest.py SHORT_BOAT_TOML


@pytest.mark.parametrize("controller", ["predictive", "thesis-ff"])
def test_recovers_within_2_s_with_no_nan_and_no_lost_steps(scenario, controller):
    rows = run_campaign(scenario, controller, seed=1, kinds=KINDS[controller])
    for r in rows:
        assert not r.get("error"), r
        assert r["finite"], (r["kind"], r["nonfinite_signals"])
        assert r["recovery_s"] is not None and r["recovery_s"] <= RECOVERY_WINDOW_S, r
        assert r["lost_steps"] == 0, r
        assert r["max_cmd_dps"] <= SLEW_LIMIT_DPS + 1e-9, r
        # the scenario's own commands: at sea (chassis rates <= 12.4 deg/s) far below the 143 deg/s of
        # predictive's power-on sweep, which max_cmd_dps must not count
        assert r["max_cmd_dps"] < 100.0, r
        assert r["detected"], (r["kind"], r["false_alarm_signals"])
        assert r["peak_los_error_deg"] < 3.0 * r["threshold_deg"], r


def test_faults_are_recorded_per_kind(scenario):
    from twin.faults import make_fault
    from twin.run import run
    f = make_fault("tick_overrun", start_s=6.5, duration_s=0.1)
    r = run(scenario, "thesis-ff", duration_s=7.0, seed=0, baseline=False, faults=[f])
    on = r.ticks["fault_tick_overrun"]
    t = r.ticks["t_s"]
    np.testing.assert_allclose(t[on > 0], [6.5, 6.55])
    late = r.diagnostics["health_tick_late"]
    assert late[np.isclose(t, 6.6)][0] == 1.0 and late.sum() == 1.0   # 3 periods since the tick at 6.45 s
    assert r.meta["faults"][0]["kind"] == "tick_overrun"
    assert not math.isnan(r.diagnostics["health_tick_late"][-1])


def test_predictive_follows_the_fast_turn_on_the_default_boat_with_its_gyro_calibration():
    """base_fast_turn (300 deg/s, 160 deg) on the default boat, seed 0: the camera lags the turn by up to 60 deg,
    so the gyro's scale and cross-axis errors (datasheet +-3 % / +-2 %) integrate into attitude error that the
    accelerometer (tau 100 s) does not remove in 2 s; the power-on sweep's gyro fit (controllers/calibration/
    gyro.py) removes them. Without it the same run is not back within 2 s (docs/faults.md, Limits). The
    reference is the boat already on its new heading (the settled turn), not the fault-free run."""
    rows = {}
    for on in (True, False):
        rows[on] = run_campaign("boat", "predictive", seed=0, kinds=("base_fast_turn",),
                                overrides={"controller.calibration.gyro_sensitivity": on})[0]
    r = rows[True]
    assert r["reference"] == "settled_fault"  # judged on the boat's new heading (twin/faults/campaign.py)
    assert r["finite"] and r["lost_steps"] == 0 and r["max_cmd_dps"] <= SLEW_LIMIT_DPS + 1e-9, r
    assert r["recovery_s"] is not None and r["recovery_s"] <= RECOVERY_WINDOW_S, r
    assert rows[False]["recovery_s"] is None, rows[False]   # still above 3.98 s after: not known to hold


def test_a_fault_after_the_runs_end_is_warned_about():
    """A fault that never fires would read as survived: the run says so in metrics.json's warnings."""
    from twin.faults import make_fault
    from twin.run import run
    r = run("still", "thesis-ff", duration_s=1.0, seed=0, baseline=False,
            faults=[make_fault("encoder_spike", start_s=5.0)])
    assert any("encoder_spike starts at 5 s" in w and "never injected" in w for w in r.metrics["warnings"])
    assert r.ticks["fault_encoder_spike"].sum() == 0
