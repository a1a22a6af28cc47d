"""Issue 10's targets for ``predictive`` against the issue's numbers, the held-still camera, the thesis stack, the
``oracle`` (twin/oracle.py: truth ahead and the drive model exactly) and the geometric LOS floor
(twin/evaluation/reachability.py), mean of seeds 0-4 as bench/bench_stabilizers.py reports them.

The bench runs 60 s; these run 30 s (the statistics window starts after the 5 s transient either way) to keep
`make test` inside its budget, and without predictive's power-on self-calibration (24 s of still base before the
scenario: it moves the absolute LOS, tests/integration/test_self_calibration_run.py, not the motion asserted here). Targets that the twin's hardware does not allow (the limit study, docs/limits.md)
are asserted as what limits them: the oracle's figure or the floor, never a loosened number.
"""
from __future__ import annotations

import numpy as np
import pytest

import twin.run as tr
from controllers.core.units import DEG
from twin.evaluation.reachability import los_floor

pytestmark = pytest.mark.slow

SEEDS = (0, 1, 2, 3, 4)
DURATION_S = 30.0
NO_CAL = {"controller.calibration.enabled": False}


def _mean(scenario, controller, key, duration_s=DURATION_S, baseline=False):
    ov = NO_CAL if controller == "predictive" else {}
    ms = [tr.run(scenario, controller, duration_s=duration_s, seed=k, baseline=baseline, overrides=ov).metrics
          for k in SEEDS]
    return ms, float(np.mean([key(m) for m in ms]))


def _tele(m):
    return m["image_motion_px"]["tele"]["rms"]


def _lost(m):
    return (m["pan"]["lost_steps"] or 0) + (m["tilt"]["lost_steps"] or 0)


def test_boat_abeam_motion_targets():
    """<= 3 px/frame tele image motion and <= 0.1 deg LOS jitter (thesis stack: 73 px)."""
    ms, tele = _mean("boat-abeam", "predictive", _tele)
    assert tele <= 3.0
    assert np.mean([m["los_jitter_deg"]["rms"] for m in ms]) <= 0.10
    assert sum(_lost(m) for m in ms) == 0


def test_shakespear_jitter_target_and_within_1_5x_of_the_oracle():
    """<= 0.15 deg LOS jitter; tele image motion within 1.5x of the oracle's (the 5 px target itself sits at the
    oracle's 4.2 px plus the gyro's prediction error: docs/limits.md)."""
    ms, tele = _mean("shakespear", "predictive", _tele)
    _, tele_oracle = _mean("shakespear", "oracle", _tele)
    assert np.mean([m["los_jitter_deg"]["rms"] for m in ms]) <= 0.15
    assert tele <= 1.5 * tele_oracle
    assert sum(_lost(m) for m in ms) == 0


def test_robot_arm_no_lost_steps_and_the_los_floor():
    """No lost steps; LOS within 1.5x of the oracle's; and nobody beats the geometric floor (the arm tips the
    desired horizon above the +20 deg stop: the 0.8 deg target is below that floor, docs/limits.md)."""
    runs = {c: tr.run("robot-arm", c, duration_s=40.0, seed=0, baseline=False,
                      overrides=NO_CAL if c == "predictive" else {}) for c in ("predictive", "oracle")}
    m, mo = runs["predictive"].metrics, runs["oracle"].metrics
    assert _lost(m) == 0
    assert m["los_error_deg"]["rms"] <= 1.5 * mo["los_error_deg"]["rms"]
    floor = los_floor(runs["oracle"].fine, -90 * DEG, 20 * DEG, runs["oracle"].fine["t_s"][0] + m["transient_s"])
    assert floor["rms"] > 0.8                       # the target is unreachable by geometry
    for r in runs.values():
        assert r.metrics["los_error_deg"]["rms"] >= floor["rms"]


@pytest.mark.parametrize("scenario", ["boat-look-down", "boat-nadir"])
def test_looking_down_never_worse_than_holding(scenario):
    """Per seed better than the camera held still, no lost steps; at nadir also within 1.5x of the oracle's LOS
    (the issue's keyhole target). The look-down's 25 dB is beyond even the oracle (17.3 dB): docs/limits.md."""
    ms, los = _mean(scenario, "predictive", lambda m: m["los_error_deg"]["rms"], baseline=True)
    for m in ms:
        assert m["los_error_deg"]["rms"] < m["los_error_hold_deg"]["rms"]
        assert _lost(m) == 0
    if scenario == "boat-nadir":
        _, los_oracle = _mean(scenario, "oracle", lambda m: m["los_error_deg"]["rms"])
        assert los <= 1.5 * los_oracle


def test_shaker_tilt_sweep_never_worse_than_holding_or_the_thesis():
    """The pointing over the whole tilt range in 10 deg steps (bench/bench_tilt_sweep.py), seed 0, 20 s."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
    from bench_tilt_sweep import PITCHES_DEG, scenario_at
    worse = []
    for p in PITCHES_DEG:
        s = scenario_at(p)
        m = tr.run(s, "predictive", duration_s=20.0, seed=0, overrides=NO_CAL).metrics
        mt = tr.run(s, "thesis", duration_s=20.0, seed=0, baseline=False).metrics
        los = m["los_error_deg"]["rms"]
        if not (los < m["los_error_hold_deg"]["rms"] and los <= mt["los_error_deg"]["rms"]):
            worse.append((p, los, m["los_error_hold_deg"]["rms"], mt["los_error_deg"]["rms"]))
        assert _lost(m) == 0
    assert not worse, worse
