"""``ptz-twin tune``: its spec checked before anything runs (cost names, the duration against the statistics window),
trials that depend on the sampler seed and the study's history only (a study extended or interrupted and resumed
has the trials of a fresh one of the same length), integer trial numbers on the convergence plot.

The study loop is checked on a cheap cost (a function of the parameters, no simulation); the command on the tiny
shaker scenario of test_tune.py.
"""
from __future__ import annotations

import csv
import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from twin.cli import main
from twin.sweep.spec import Range, SpecError, load_tune
from twin.sweep import tune

pytestmark = pytest.mark.integration

SHAKER = """description = "test: the shaker after a short still start"
duration_s = 6.0
seed = 0
[base]
kind = "shaker"
start_still_s = 2.5
fade_in_s = 1.0
"""
SPEC = """description = "test tune checks"
scenarios = ["t-shaker.toml"]
controller = "thesis"
seeds = [10]
duration_s = 6.0
trials = 3
sampler_seed = 0

[params]
"controller.tilt_pid.gains.k_rad_s_per_rad" = {low = 2.0, high = 20.0, log = true}
"controller.tilt_pid.gains.td_s" = {low = 0.0, high = 0.05}

[cost]
"image_motion_px.tele.rms" = {weight = 2.0, relative = true}
"saturated_fraction.tilt" = 2.0
"""


def _spec(folder: Path, text: str = SPEC) -> Path:
    (folder / "t-shaker.toml").write_text(SHAKER)
    p = folder / "tune.toml"
    p.write_text(text)
    return p


def _one_line_exit_2(capsys, spec: Path, out: Path) -> str:
    assert main(["tune", str(spec), "--jobs", "1", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ptz-twin: error: ") and "\n" not in err and "Traceback" not in err and str(spec) in err
    assert not out.exists()                  # nothing ran: no runs/, baselines/, spec.toml, study.db
    return err


# ------------------------------------------------------------------------------------------ checked up front

def test_a_misspelled_cost_key_is_refused_before_anything_runs(tmp_path, capsys):
    spec = _spec(tmp_path, SPEC.replace('"saturated_fraction.tilt" = 2.0', '"saturated_fraction.tlit" = 2.0'))
    err = _one_line_exit_2(capsys, spec, tmp_path / "out")
    assert 'cost."saturated_fraction.tlit" is not a metric' in err and "nearest: saturated_fraction.tilt" in err
    with pytest.raises(SpecError, match=r'cost."los_jitter_deg.rmss" is not a metric.*nearest: los_jitter_deg.rms'):
        load_tune(_spec(tmp_path, SPEC + '"los_jitter_deg.rmss" = 1.0\n'), check=False)


def test_a_duration_too_short_is_refused_with_the_start_up_and_the_minimum(tmp_path, capsys):
    """Not the old `cost."image_motion_px.tele.rms" is not a metric of a run` after the hand design's runs: the
    start-up (3.5 s), when the window opens, and the shortest duration (6 s: a 1 s window)."""
    spec = _spec(tmp_path, SPEC.replace("duration_s = 6.0", "duration_s = 4.0"))
    err = _one_line_exit_2(capsys, spec, tmp_path / "out")
    assert "duration_s = 4 is too short for t-shaker with thesis" in err and "3.5 s start-up" in err
    assert "opens at 4.5 s" in err and "expected duration_s >= 6 s" in err
    assert "is not a metric" not in err


def test_a_cost_without_a_value_on_the_hand_design_names_the_run(tmp_path):
    spec = load_tune(_spec(tmp_path), check=False)
    row = {"run_id": "t-shaker__thesis__s10__x", "scenario": "t-shaker", "seed": 10, "status": "ok",
           "duration_s": 6.0, "image_motion_px.tele.rms": 100.0, "saturated_fraction.tilt": None,
           "warnings": ["something the run said"]}
    with pytest.raises(SpecError, match=r'cost."saturated_fraction.tilt" has no value on the hand design\'s run '
                                        r"t-shaker__thesis__s10__x .*its warnings: something the run said"):
        tune._Cost(spec, [row]).check_reference([row])


# ------------------------------------------------------------------------------------------- reproducibility

RANGES = (Range("x", 0.1, 10.0, log=True), Range("y", -1.0, 1.0), Range("n", 1, 4, integer=True),
          Range("kind", choices=("a", "b")))


def _objective(calls: list | None = None, interrupt_at: int | None = None):
    """A cheap cost of the parameters; pruned where x > 8 (an invalid combination); Ctrl-C on call ``interrupt_at``."""
    import optuna

    def objective(trial):
        p = {r.key: tune._suggest(trial, r) for r in RANGES}
        if calls is not None:
            calls.append(p)
            if interrupt_at is not None and len(calls) == interrupt_at:
                raise KeyboardInterrupt
        if p["x"] > 8.0:
            trial.set_user_attr("pruned_because", "x > 8")
            raise optuna.TrialPruned()
        return (math.log(p["x"]) - 1.0) ** 2 + p["y"] ** 2 + 0.1 * p["n"] + (0.5 if p["kind"] == "a" else 0.0)
    return objective


def _study(path: Path, hand: bool = True):
    study = tune.open_study(path)
    if hand and not study.get_trials(deepcopy=False):
        study.enqueue_trial({"x": 1.0, "y": 0.0, "n": 2, "kind": "a"}, user_attrs={"hand_design": True})
    return study


def _finished(path: Path) -> list[tuple]:
    from optuna.trial import TrialState
    trials = tune.open_study(path).get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED))
    return [(t.state.name, t.value, tuple(sorted(t.params.items()))) for t in trials]


def test_extended_and_resumed_studies_have_the_trials_of_a_fresh_one(tmp_path):
    """3 trials then extended to 12 = a fresh 12 = one interrupted by Ctrl-C during its 5th trial and resumed to 12;
    past TPE's 10 random start-up trials, and with a pruned trial among them. Another sampler seed gives other
    trials (the check is not vacuous)."""
    fresh = tmp_path / "fresh.db"
    tune.optimize(_study(fresh), _objective(), 12, sampler_seed=7)
    want = _finished(fresh)
    assert len(want) == 12 and want[0][2] == (("kind", "a"), ("n", 2), ("x", 1.0), ("y", 0.0))
    assert any(s == "PRUNED" for s, _, _ in want) and len({p for _, _, p in want}) == 12

    ext = tmp_path / "extended.db"
    tune.optimize(_study(ext), _objective(), 3, sampler_seed=7)
    assert _finished(ext) == want[:3]
    tune.optimize(_study(ext), _objective(), 12, sampler_seed=7)        # a new session: --trials 12
    assert _finished(ext) == want

    cut = tmp_path / "interrupted.db"
    calls: list = []
    with pytest.raises(KeyboardInterrupt):
        tune.optimize(_study(cut), _objective(calls, interrupt_at=5), 12, sampler_seed=7)
    assert len(_finished(cut)) == 4
    tune.optimize(_study(cut), _objective(calls), 12, sampler_seed=7)
    assert _finished(cut) == want
    assert calls[4] == calls[5]          # the interrupted trial's values proposed again

    other = tmp_path / "other.db"
    tune.optimize(_study(other), _objective(), 12, sampler_seed=8)
    assert _finished(other)[0] == want[0] and _finished(other)[1:] != want[1:]


def test_a_trial_left_running_by_a_killed_process_is_marked_failed_and_proposed_again(tmp_path):
    """A kill (no Ctrl-C handler ran) leaves the trial RUNNING in study.db: the next session marks it failed and
    its values are the next trial's."""
    path = tmp_path / "killed.db"
    tune.optimize(_study(path), _objective(), 4, sampler_seed=3)
    study = _study(path)
    study.sampler = tune._sampler(tune.trial_seed(3, 4))
    left = study.ask()
    left_params = {r.key: tune._suggest(left, r) for r in RANGES}            # then the process dies
    tune.optimize(_study(path), _objective(), 6, sampler_seed=3)
    from optuna.trial import TrialState
    trials = tune.open_study(path).get_trials(deepcopy=False)
    assert [t.state for t in trials].count(TrialState.FAIL) == 1
    assert trials[5].params == left_params
    fresh = tmp_path / "fresh.db"
    tune.optimize(_study(fresh), _objective(), 6, sampler_seed=3)
    assert _finished(path) == _finished(fresh)


def _trials_csv(out: Path) -> list[dict]:
    with open(out / "trials.csv") as f:
        return list(csv.DictReader(f))


def test_the_command_extended_gives_the_trials_of_a_fresh_one(tmp_path):
    """`ptz-twin tune` 3 trials, then --trials 5 in the same folder = a fresh --trials 5 (trials.csv, best.toml)."""
    spec = _spec(tmp_path)
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["tune", str(spec), "--jobs", "1", "--out", str(a), "--quiet"]) == 0
    assert len(_trials_csv(a)) == 3
    assert main(["tune", str(spec), "--jobs", "1", "--out", str(a), "--quiet", "--trials", "5"]) == 0
    assert main(["tune", str(spec), "--jobs", "1", "--out", str(b), "--quiet", "--trials", "5"]) == 0
    assert _trials_csv(a) == _trials_csv(b) and len(_trials_csv(b)) == 5
    assert (a / "best.toml").read_text() == (b / "best.toml").read_text()
    # the runs carry the tuned parameters (param.*), so the held-out tables and plots name configurations by value
    import json
    from twin.sweep.tables import config_labels
    rows = [json.loads(p.read_text()) for p in (b / "runs").glob("*.json")]
    assert len(rows) == 5
    k, td = "controller.tilt_pid.gains.k_rad_s_per_rad", "controller.tilt_pid.gains.td_s"
    hand = next(r for r in rows if r[f"param.{k}"] == 6.38 and r[f"param.{td}"] == 0.01)
    assert config_labels(rows)[hand["config_id"]] == f"k_rad_s_per_rad = 6.38, td_s = 0.01 ({hand['config_id']})"


def test_the_convergence_plot_numbers_trials_with_integers(tmp_path, monkeypatch):
    from optuna.trial import TrialState
    import matplotlib.figure
    ticks = []
    real = matplotlib.figure.Figure.savefig

    def spy(self, *a, **kw):
        self.canvas.draw()
        ticks.extend(self.axes[0].get_xticks())
        return real(self, *a, **kw)
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    trials = [SimpleNamespace(number=i, value=v, state=TrialState.COMPLETE) for i, v in enumerate((1.0, 0.8, 0.9))]
    tune._convergence_plot(tmp_path / "c.png", trials, 1.0)
    assert ticks and all(float(t).is_integer() for t in ticks), ticks
    assert (tmp_path / "c.png").stat().st_size > 0
