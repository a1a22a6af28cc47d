"""A run processed in segments (issue 12 sec. 4, docs/speed.md "Long runs") against the oracle, the whole-run path.

The same run twice, whole and streamed in 3 s segments (four of them over 12 s, the segment boundaries falling
between 30 fps image frames and inside the statistics window): the metrics agree exactly for maxima, counts and
the percentiles of values computed row by row (the spool ranks the same values), and within REL_TOL for sums and
means (the order of the floating-point additions differs, ~1e-16 per segment); timeseries.csv is byte-identical;
the recorder's segments, put end to end, are the whole-run tables.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import twin.run as tr
from controllers.core.overrides import flatten
from twin.evaluation import streaming as S
from twin.evaluation.metrics import _stats, compute_metrics, desired_out_of_reach

#: sums and means over segments vs numpy's pairwise sums over the whole arrays (module doc)
REL_TOL = 1e-12
#: figures that are maxima, counts or order statistics of row-wise values: identical
EXACT = ("los_error_deg.max", "los_error_deg.p95", "roll_error_deg.max", "image_motion_px.wide.p95",
         "image_motion_px.tele.p95", "pan.tracking_error_deg.max", "tilt.tracking_error_deg.max", "pan.lost_steps",
         "tilt.lost_steps", "los_error_hold_deg.max", "los_error_hold_deg.p95", "desired_out_of_reach.samples",
         "transient_s", "duration_s")
_CLOCK = {"wall_s", "realtime_factor"}


def _assert_same_metrics(whole: dict, streamed: dict) -> None:
    a = flatten({k: v for k, v in whole.items() if k not in _CLOCK})
    b = flatten({k: v for k, v in streamed.items() if k not in _CLOCK})
    assert a.keys() == b.keys()
    for k, x in a.items():
        y = b[k]
        if k in EXACT or not isinstance(x, float):
            assert x == y, (k, x, y)
        else:
            assert y == pytest.approx(x, rel=REL_TOL, abs=1e-300), (k, x, y)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    whole = tr.run("boat", "thesis", duration_s=12.0, seed=3)
    streamed = tr.run("boat", "thesis", duration_s=12.0, seed=3, segment_s=3.0)
    out = tmp_path_factory.mktemp("w")
    return whole, streamed, whole.write(out / "whole", rrd=False, plots=False), \
        streamed.write(out / "streamed", rrd=True, plots=False)


def test_a_streamed_run_has_the_whole_runs_metrics(pair):
    whole, streamed, _, _ = pair
    assert "stream" not in whole.meta and streamed.meta["stream"]["segments"] == 4
    assert whole.metrics["los_error_deg"]["rms"] > 0.1 and whole.metrics["image_motion_px"]["tele"]["p95"] > 1
    assert whole.metrics["los_error_hold_deg"]["rms"] > 1.0              # the hold baseline streamed too
    _assert_same_metrics(whole.metrics, streamed.metrics)


def test_a_streamed_run_writes_the_whole_runs_csv_and_a_full_rate_recording(pair):
    whole, streamed, pw, ps = pair
    assert pw["timeseries"].read_bytes() == ps["timeseries"].read_bytes()
    # below the decimation limits the kept tables are the whole run's, row for row
    assert streamed.meta["stream"]["decimation"] == {"ticks": 1, "fine": 1, "imu": 1}
    for tab in ("ticks", "fine", "imu", "diagnostics"):
        w, s = getattr(whole, tab), getattr(streamed, tab)
        assert w.keys() == s.keys()
        for k in w:
            np.testing.assert_array_equal(w[k], s[k], err_msg=f"{tab}[{k!r}]")
    from tests.integration.test_recording import read_entities, timed_column
    ents = read_entities(ps["recording"])
    t, _ = timed_column(ents["/plots/los_error_deg"], "Scalars:scalars")
    np.testing.assert_allclose(t, whole.fine["t_s"], atol=1e-9)          # every 200 Hz sample, once
    t, _ = timed_column(ents["/plots/imu/gyro"], "Scalars:scalars")
    assert t.size == whole.imu["t_s"].size


def test_the_segments_end_to_end_are_the_whole_run_and_feed_the_same_metrics():
    """The recorder's segments (Twin.run with a Streaming sink) against one whole Twin.run of the same seed, and
    StreamingMetrics fed those segments against compute_metrics / desired_out_of_reach (a tilt range narrow enough
    that the desired axis leaves it, so the reach figures are not all zero)."""
    from twin.loop.recorder import Streaming
    s = tr.resolve_scenario("boat", duration_s=8.0, seed=5)
    runs = []
    for streaming in (None, True):
        ts = tr.setup_twin(s)
        ctrl = tr.make_controller("thesis", s, {}, None, drive=ts.config.model.drive)
        segs = []
        kw = {} if streaming is None else {"streaming": Streaming(37, segs.append, max_rows=(40, 200, 500))}
        runs.append((ts.twin.run(ctrl, 8.0, desired_fn=ts.desired_fn, **kw), segs))
    (whole, _), (rec, segs) = runs
    assert len(segs) == math.ceil(160 / 37) and segs[-1].last and not segs[0].last
    for tab in ("ticks", "fine", "imu", "diagnostics"):
        for k, v in getattr(whole, tab).items():
            np.testing.assert_array_equal(np.concatenate([getattr(g, tab)[k] for g in segs]), v, err_msg=k)
    # the tables kept: every k-th row, at most max_rows
    assert rec.decimation == {"ticks": 4, "fine": 8, "imu": 8}
    np.testing.assert_array_equal(rec.ticks["t_s"], whole.ticks["t_s"][::4])
    np.testing.assert_array_equal(rec.fine["cam_quat_ned_wxyz"], whole.fine["cam_quat_ned_wxyz"][::8])
    np.testing.assert_array_equal(rec.imu["gyro_rad_s"], whole.imu["gyro_rad_s"][::8])
    rng = (-0.45, -0.35)
    sm = S.StreamingMetrics({}, transient_s=2.0, tilt_range_rad=rng)
    for g in segs:
        sm.add(g.ticks, g.fine, last=g.last)
    _assert_same_metrics(compute_metrics(whole.ticks, whole.fine, {}, transient_s=2.0), sm.result())
    reach = desired_out_of_reach(whole.fine, *rng)
    assert reach["samples"] > 0
    assert sm.reach == reach


@pytest.mark.parametrize("scenario", ["step-pan-20", "sine-tilt-1.0hz"])
def test_a_streamed_joint_experiment_has_the_whole_runs_response(scenario):
    whole = tr.run(scenario, duration_s=4.0)
    streamed = tr.run(scenario, duration_s=4.0, segment_s=1.0)
    _assert_same_metrics(whole.metrics, streamed.metrics)


@pytest.mark.parametrize("limit", [S.SELECT_LIMIT, 7])
def test_spooled_percentiles_are_numpys_with_ties_and_a_narrowing_selection(monkeypatch, limit):
    monkeypatch.setattr(S, "SELECT_LIMIT", limit)
    monkeypatch.setattr(S, "SELECT_BINS", 4)
    rng = np.random.default_rng(0)
    x = np.concatenate((rng.normal(size=997), np.full(40, 1.25), [np.nan, -np.inf, 0.0], rng.normal(size=3)))
    chunks = [x[:100], x[100:101], x[101:900], x[900:]]
    got = S.spooled_stats(lambda: iter(chunks))
    assert got == _stats(x)
    assert S.spooled_stats(lambda: iter([np.full(9, 2.0)])) == _stats(np.full(9, 2.0))   # all equal: no narrowing
    assert S.spooled_stats(lambda: iter([np.array([np.nan])])) is None


def test_segment_lengths_are_checked_and_long_runs_stream_by_default():
    assert tr.stream_segment_s(600.0) is None and tr.stream_segment_s(600.5) == tr.STREAM_SEGMENT_S
    assert tr.stream_segment_s(3600.0, video=True) is None and tr.stream_segment_s(3600.0, 0) is None
    assert tr.stream_segment_s(10.0, 2.5) == 2.5
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(tr.OverrideError, match="segment_s"):
            tr.stream_segment_s(10.0, bad)
    with pytest.raises(tr.OverrideError, match="EIS"):
        tr.stream_segment_s(10.0, 5.0, eis=True)


def test_a_recording_written_in_segments_holds_the_same_rows_as_one_written_whole(tmp_path):
    """RecordingWriter.add per segment against write_recording of the whole tables (synthetic run of
    tests/integration/test_recording.py with a fault active across the segment boundary: its start and end are
    logged once each, not again at the boundary)."""
    from tests.integration.test_recording import read_entities, synthetic_run
    from twin.outputs.recording import RecordingWriter, write_recording
    ticks, fine, imu, meta = synthetic_run(4.0)
    ticks["fault_imu_dropout"] = ((ticks["t_s"] >= 1.0) & (ticks["t_s"] < 3.0)).astype(float)
    write_recording(tmp_path / "whole.rrd", ticks, fine, imu, meta)
    w = RecordingWriter(tmp_path / "seg.rrd", meta)
    for lo, hi in ((0.0, 2.0), (2.0, 4.0)):
        part = lambda tab: {k: v[(tab["t_s"] >= lo) & (tab["t_s"] < hi)] for k, v in tab.items()}  # noqa: E731
        w.add(part(ticks), part(fine), part(imu))
    w.close()

    def rows(path):
        return {e: sorted(float(t) for b in batches if "sim_time" in b.schema.names
                          for t in b.column("sim_time").cast("int64").to_numpy())
                for e, batches in read_entities(path).items()}
    whole, seg = rows(tmp_path / "whole.rrd"), rows(tmp_path / "seg.rrd")
    assert whole.keys() == seg.keys() and "/faults" in whole and len(whole["/faults"]) == 2
    for e in whole:
        assert seg[e] == whole[e], e
