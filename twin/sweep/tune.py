"""``ptz-twin tune SPEC.toml``: an Optuna study over controller parameters with a declared cost.

Trial 0 is the hand design (the parameters' current values, when they lie in the ranges); then Optuna's TPE sampler
(seeded: ``sampler_seed``) proposes values. A trial's cost is the mean over scenarios x tuning seeds of
sum(weight x term), a ``relative`` term divided by the hand design's value on the same (scenario, seed). A trial whose
values the controller refuses, or whose simulation goes unstable, is pruned (recorded, no cost). Each trial's runs
run in parallel on the sweep backend (local processes or Ray, twin/sweep/runner.py); trials run one after the other,
so a study is reproducible from its seed.

The out folder holds ``study.db`` (Optuna's SQLite storage: the study resumes where it stopped), ``runs/`` and
``baselines/`` (one file per finished run, shared by the trials and the held-out check), and, at the end,
``best.toml`` (the best parameters as an ``[overrides]`` table, usable in a scenario file or as ``--set``),
``trials.csv``, ``convergence.png``, ``holdout/`` (the hand design and the best on the held-out seeds: the sweep
tables) and ``report.md``.
"""
from __future__ import annotations

import contextlib
import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twin.sweep.runner import atomic_path, atomic_write_text, execute_tasks, make_backend, make_tasks
from twin.sweep.spec import SpecError, TuneSpec, _try_config
from twin.sweep import tables

STUDY_NAME = "tune"


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"cannot write {v!r} as a TOML override")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ValueError(f"cannot write {v!r} as a TOML value")


def overrides_toml(overrides: dict[str, Any], header: str = "") -> str:
    """An ``[overrides]`` table (the scenario files' form; each line is also a ``--set key=value``)."""
    lines = [f"# {h}" if h else "#" for h in header.splitlines()] if header else []
    lines.append("[overrides]")
    lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in overrides.items()]
    return "\n".join(lines) + "\n"


def set_flags(overrides: dict[str, Any]) -> str:
    return " ".join(f"--set {k}={_toml_value(v).replace(' ', '')}" for k, v in overrides.items())


def hand_values(spec: TuneSpec) -> dict[str, Any]:
    """The parameters' values in the controller as configured by the spec (the hand design), read from its
    ``config`` dataclass along each dotted key; keys it cannot resolve are left out."""
    from scenarios.loader import load
    from twin.run import make_controller, twin_config
    from twin.sweep.runner import split_overrides
    s = load(spec.scenarios[0])
    twin_o, ctrl_o = split_overrides({**s.overrides, **dict(spec.overrides)})
    cfg = twin_config(s, twin_o)
    ctrl = make_controller(spec.controller, s, {k[len("controller."):]: v for k, v in ctrl_o.items()},
                           s.experiment.desired_euler if s.experiment else None,
                           period_s=cfg.model.loop.controller_dt_s, drive=cfg.model.drive)
    out = {}
    for r in spec.params:
        ctrl_key = r.key.startswith("controller.")
        obj: Any = getattr(ctrl, "config", None) if ctrl_key else cfg
        try:
            for part in r.key.split(".")[1 if ctrl_key else 0:]:
                obj = getattr(obj, part)
        except AttributeError:
            continue
        out[r.key] = obj
    return out


def _in_range(r, v: Any) -> bool:
    if r.choices:
        return v in r.choices
    return isinstance(v, (int, float)) and not isinstance(v, bool) and r.low <= v <= r.high


@dataclass
class TuneResult:
    best_params: dict[str, Any]
    best_cost: float
    best_trial: int
    hand_params: dict[str, Any]
    hand_cost: float | None
    trials_complete: int
    trials_pruned: int
    paths: dict[str, Path] = field(default_factory=dict)
    holdout: list[dict[str, Any]] = field(default_factory=list)


class _Cost:
    """The declared cost of a set of rows, against the hand design's rows of the same (scenario, seed)."""

    def __init__(self, spec: TuneSpec, reference_rows: list[dict[str, Any]] | None):
        self.spec = spec
        self.ref = {(r["scenario"], r["seed"]): r for r in reference_rows or []}

    def check_reference(self, rows: list[dict[str, Any]]) -> None:
        """Every cost key is a metric of the hand design's runs, with a value (and a non-zero one if relative)."""
        for r in rows:
            if r.get("status") != "ok":
                raise SpecError(f"{self.spec.path}: the hand design's run {r['run_id']} is unstable "
                                f"({r.get('error')}); the cost needs a stable reference")
            for t in self.spec.cost:
                if t.key not in r:
                    keys = sorted(k for k in r if not k.startswith("param.") and k not in
                                  ("run_id", "config_id", "scenario", "controller", "seed", "status", "error"))
                    raise SpecError(f"{self.spec.path}: cost.\"{t.key}\" is not a metric of a run; metrics: "
                                    f"{', '.join(keys)}")
                if r[t.key] is None:
                    raise SpecError(f"{self.spec.path}: cost.\"{t.key}\" has no value on the hand design's run "
                                    f"{r['run_id']} ({r['scenario']} seed {r['seed']}, {self.spec.controller}); "
                                    "expected a metric this controller and scenario produce (e.g. no "
                                    "saturated_fraction without a rate limit, no attenuation_db on a still base)"
                                    + (f"; its warnings: {'; '.join(r['warnings'])}" if r.get("warnings") else ""))
                if t.relative and r[t.key] == 0:
                    raise SpecError(f"{self.spec.path}: cost.\"{t.key}\" is relative but the hand design's value is "
                                    f"0 on {r['scenario']} seed {r['seed']}; expected relative = false for it")

    def __call__(self, rows: list[dict[str, Any]]) -> tuple[float | None, dict[str, float], str | None]:
        """(cost, mean weighted value per term, why there is no cost)."""
        per_term = {t.key: [] for t in self.spec.cost}
        for r in rows:
            if r.get("status") != "ok":
                return None, {}, f"unstable on {r['scenario']} seed {r['seed']}: {r.get('error')}"
            for t in self.spec.cost:
                v = r.get(t.key)
                if v is None or not math.isfinite(v):
                    return None, {}, f"{t.key} has no value on {r['scenario']} seed {r['seed']}"
                if t.relative:
                    v = v / self.ref[(r["scenario"], r["seed"])][t.key]
                per_term[t.key].append(t.weight * v)
        terms = {k: float(np.mean(v)) for k, v in per_term.items()}
        return float(sum(terms.values())), terms, None


def _suggest(trial, r) -> Any:
    if r.choices:
        return trial.suggest_categorical(r.key, list(r.choices))
    if r.integer:
        return trial.suggest_int(r.key, int(r.low), int(r.high), log=r.log)
    return trial.suggest_float(r.key, r.low, r.high, log=r.log)


def trial_seed(sampler_seed: int, n: int) -> int:
    """The sampler's seed for the trial that follows ``n`` finished ones: a function of ``sampler_seed`` and ``n``
    alone, so a study's trials depend on its seed and its history only (not on how many sessions ran it)."""
    return int(np.random.SeedSequence([sampler_seed, n]).generate_state(1)[0])


def _sampler(seed: int):
    import warnings
    import optuna
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)    # multivariate TPE
        return optuna.samplers.TPESampler(seed=seed, multivariate=True)


def _finished(study) -> list:
    from optuna.trial import TrialState
    return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED))


def open_study(path: Path):
    """The study in the SQLite file ``path`` (created if missing). A trial left running (the process was killed)
    is marked failed: it has no cost, the sampler ignores it, and the next trial proposes its values again (same
    history, same seed: :func:`optimize`)."""
    import optuna
    from optuna.trial import TrialState
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = optuna.storages.RDBStorage(f"sqlite:///{path.resolve()}")
    study = optuna.create_study(study_name=STUDY_NAME, storage=storage, direction="minimize", load_if_exists=True,
                                sampler=_sampler(0))
    for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        storage.set_trial_state_values(t._trial_id, TrialState.FAIL)    # interrupted before: not resumed as such
    return study


def optimize(study, objective, total: int, sampler_seed: int, on_trial=None) -> None:
    """Ask and tell trials one at a time until the study has ``total`` finished (complete or pruned) ones. Before
    each ask the sampler (multivariate TPE) is made anew with :func:`trial_seed` (``sampler_seed``, finished trials
    so far): a trial's values depend on the seed and the study's history only, so a study run in one session, or
    extended (``--trials``), or interrupted and resumed, has the trials of a fresh one of the same length (given
    the same costs: the twin is deterministic). ``objective(trial)`` returns the cost or raises
    ``optuna.TrialPruned``; anything else (Ctrl-C) marks the trial failed and propagates."""
    import optuna
    from optuna.trial import TrialState
    while (n := len(_finished(study))) < total:
        study.sampler = _sampler(trial_seed(sampler_seed, n))
        trial = study.ask()
        try:
            value = objective(trial)
        except optuna.TrialPruned:
            study.tell(trial, state=TrialState.PRUNED)
        except BaseException:
            with contextlib.suppress(Exception):
                study.tell(trial, state=TrialState.FAIL)
            raise
        else:
            study.tell(trial, value)
        if on_trial is not None:
            on_trial(study, trial)


def run_tune(spec: TuneSpec, out: str | Path, *, jobs: int | None = None, ray: str | None = None,
             trials: int | None = None, progress: bool = True) -> TuneResult:
    import optuna
    from optuna.trial import TrialState
    from tqdm import tqdm
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "spec.toml", Path(spec.path).read_text())
    total = trials if trials is not None else spec.trials
    hand = hand_values(spec)
    hand_cfg = {**dict(spec.overrides), **hand}
    with make_backend(jobs, ray) as backend:
        varied = [r.key for r in spec.params]     # the rows' param.* columns: tables and plots name them by value
        ref_tasks = make_tasks(spec.scenarios, [spec.controller], [hand_cfg], spec.seeds, spec.duration_s, varied)
        ref_rows = execute_tasks(ref_tasks, out, backend, progress=progress, desc="hand design").rows
        cost = _Cost(spec, ref_rows)
        cost.check_reference(ref_rows)
        hand_cost = cost(ref_rows)[0]
        study = open_study(out / "study.db")
        finished = _finished(study)
        hand_tried = any(t.user_attrs.get("hand_design") and t.state in (TrialState.COMPLETE, TrialState.PRUNED,
                                                                           TrialState.WAITING)
                         for t in study.get_trials(deepcopy=False))
        if not hand_tried and all(_in_range(r, hand.get(r.key)) for r in spec.params):
            study.enqueue_trial({r.key: hand[r.key] for r in spec.params}, user_attrs={"hand_design": True})

        def objective(trial):
            params = {r.key: _suggest(trial, r) for r in spec.params}
            cfg = {**dict(spec.overrides), **params}
            try:
                for sc in spec.scenarios:
                    _try_config(Path(spec.path), sc, spec.controller, cfg, "trial")
            except SpecError as e:
                trial.set_user_attr("pruned_because", str(e).split(": ", 2)[-1])
                raise optuna.TrialPruned() from None
            tasks = make_tasks(spec.scenarios, [spec.controller], [cfg], spec.seeds, spec.duration_s, varied)
            rows = execute_tasks(tasks, out, backend, progress=False).rows
            c, terms, why = cost(rows)
            if c is None:
                trial.set_user_attr("pruned_because", why)
                raise optuna.TrialPruned()
            for k, v in terms.items():
                trial.set_user_attr(f"term:{k}", v)
            return c

        bar = tqdm(total=total, initial=min(len(finished), total), desc="tune", unit="trial",
                   disable=not progress, dynamic_ncols=True)

        def callback(st, tr):
            bar.update(1)
            try:
                bar.set_postfix(best=f"{st.best_value:.4g}")
            except ValueError:
                pass
        try:
            optimize(study, objective, total, spec.sampler_seed, on_trial=callback)
        finally:
            bar.close()
        trials_all = study.get_trials(deepcopy=False)
        complete = [t for t in trials_all if t.state == TrialState.COMPLETE]
        if not complete:
            raise SpecError(f"{spec.path}: no trial finished with a cost (all {len(trials_all)} pruned: "
                            f"{trials_all[-1].user_attrs.get('pruned_because') if trials_all else 'none ran'}); "
                            "expected ranges where the controller runs")
        best = study.best_trial
        best_params = {r.key: best.params[r.key] for r in spec.params}
        best_cfg = {**dict(spec.overrides), **best_params}
        result = TuneResult(best_params, float(best.value), best.number, hand, hand_cost, len(complete),
                            sum(t.state == TrialState.PRUNED for t in trials_all))
        paths = result.paths
        header = (f"ptz-twin tune {Path(spec.path).name}: the best of {len(complete)} trials (trial {best.number}), "
                  f"cost {best.value:.6g} on the tuning seeds {list(spec.seeds)}"
                  + (f" (hand design {hand_cost:.6g})" if hand_cost is not None else "") +
                  f"\nuse it in a scenario file, or on the command line:\n  ptz-twin run {Path(spec.scenarios[0]).stem} "
                  f"--controller {spec.controller} {set_flags(best_cfg)}")
        paths["best"] = out / "best.toml"
        atomic_write_text(paths["best"], overrides_toml(best_cfg, header))
        paths["trials"] = out / "trials.csv"
        atomic_write_text(paths["trials"], _trials_csv(trials_all, spec))
        paths["convergence"] = out / "convergence.png"
        _convergence_plot(paths["convergence"], trials_all, hand_cost)
        if spec.holdout_seeds:
            tasks = make_tasks(spec.scenarios, [spec.controller], [hand_cfg, best_cfg], spec.holdout_seeds,
                               spec.duration_s, varied)
            rows = execute_tasks(tasks, out, backend, progress=progress, desc="held-out seeds").rows
            ho = out / "holdout"
            ho.mkdir(exist_ok=True)
            metrics = list(dict.fromkeys([t.key for t in spec.cost] + ["image_motion_px.tele.rms",
                                                                      "los_error_deg.rms", "los_jitter_deg.rms"]))
            for k, v in tables.write_all(ho, rows, metrics, "Held-out seeds: hand design vs tuned").items():
                paths[f"holdout:{k}"] = v
            result.holdout = rows
        paths["report"] = out / "report.md"
        atomic_write_text(paths["report"], _report(spec, result, trials_all, hand_cfg, best_cfg, out))
    return result


def _trials_csv(trials, spec: TuneSpec) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    terms = [f"term:{t.key}" for t in spec.cost]
    w.writerow(["number", "state", "cost"] + [r.key for r in spec.params] + terms + ["note"])
    for t in trials:
        w.writerow([t.number, t.state.name, "" if t.value is None else repr(t.value)]
                   + [t.params.get(r.key, "") for r in spec.params]
                   + [t.user_attrs.get(k, "") for k in terms]
                   + ["interrupted: no cost; its values were proposed again as the next trial"
                      if t.state.name == "FAIL" else "hand design" if t.user_attrs.get("hand_design")
                      else t.user_attrs.get("pruned_because", "")])
    return buf.getvalue()


def _convergence_plot(path: Path, trials, hand_cost: float | None) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.trial import TrialState
    done = [(t.number, t.value) for t in trials if t.state == TrialState.COMPLETE]
    pruned = [t.number for t in trials if t.state == TrialState.PRUNED]
    fig, ax = plt.subplots(figsize=(7, 4))
    if done:
        n, v = np.array(done, dtype=float).T
        ax.plot(n, v, "o", ms=4, alpha=0.6, label="trial cost")
        ax.step(n, np.minimum.accumulate(v), where="post", lw=2, label="best so far")
        if pruned:
            ax.plot(pruned, np.full(len(pruned), np.max(v)), "x", color="grey", label="pruned (invalid or unstable)")
    if hand_cost is not None:
        ax.axhline(hand_cost, color="k", ls="--", lw=1, label=f"hand design ({hand_cost:.3g})")
    costs = [v for _, v in done] + ([hand_cost] if hand_cost is not None else [])
    log = bool(costs) and min(costs) > 0 and max(costs) / min(costs) > 20
    if log:       # a few trials that lose steps cost 100x the rest: a log axis keeps the convergence readable
        ax.set_yscale("log")
    from matplotlib.ticker import MaxNLocator
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))      # trial numbers are integers
    ax.set_xlabel("trial")
    ax.set_ylabel("cost (tuning seeds)" + (", log scale" if log else ""))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)


def holdout_comparison(rows: list[dict[str, Any]], hand_cid: str, best_cid: str, metrics: list[str]) -> list[dict]:
    """Per scenario and metric: the mean over the held-out seeds of the hand design and of the best, and the change."""
    out = []
    for sc in dict.fromkeys(r["scenario"] for r in rows):
        for m in metrics:
            def mean(cid):
                v = [r.get(m) for r in rows if r["scenario"] == sc and r["config_id"] == cid and r.get("status") == "ok"]
                v = [x for x in v if x is not None]
                return float(np.mean(v)) if v else None
            h, b = mean(hand_cid), mean(best_cid)
            out.append({"scenario": sc, "metric": m, "hand": h, "tuned": b,
                        "change_pct": None if not h or b is None else 100.0 * (b - h) / h})
    return out


def _report(spec: TuneSpec, result: TuneResult, trials, hand_cfg, best_cfg, out: Path) -> str:
    from twin.sweep.runner import digest
    f = lambda x, nd=4: "-" if x is None else f"{x:.{nd}g}"   # noqa: E731
    lines = [f"# Tuning {Path(spec.path).name}", ""]
    if spec.description:
        lines += [spec.description, ""]
    lines += [f"Controller `{spec.controller}` on {', '.join(Path(s).stem for s in spec.scenarios)}, tuning seeds "
              f"{list(spec.seeds)}, {f(spec.duration_s) if spec.duration_s else 'scenario'} s per run; "
              f"{result.trials_complete} trials with a cost, {result.trials_pruned} pruned "
              f"(Optuna TPE, sampler seed {spec.sampler_seed}).", "",
              "Cost = mean over runs of " + " + ".join(f"{t.weight:g} x {t.key}" + (" / hand design" if t.relative
                                                                                   else "") for t in spec.cost)
              + f". Hand design: {f(result.hand_cost)}; best: {f(result.best_cost)} (trial {result.best_trial}).",
              "", "![convergence](convergence.png)", "", "| parameter | hand design | tuned |", "|---|---|---|"]
    for k, v in result.best_params.items():
        lines.append(f"| `{k}` | {f(result.hand_params.get(k), 6) if isinstance(result.hand_params.get(k), float) else result.hand_params.get(k, '-')} "
                     f"| {f(v, 6) if isinstance(v, float) else v} |")
    lines += ["", f"`best.toml` holds them as an `[overrides]` table; on the command line:", "", "```",
              f"ptz-twin run {Path(spec.scenarios[0]).stem} --controller {spec.controller} {set_flags(best_cfg)}", "```"]
    if result.holdout:
        hand_cid = "c" + digest({k: hand_cfg[k] for k in sorted(hand_cfg)}, 8)
        best_cid = "c" + digest({k: best_cfg[k] for k in sorted(best_cfg)}, 8)
        metrics = list(dict.fromkeys(["image_motion_px.tele.rms", "los_error_deg.rms", "los_jitter_deg.rms"]
                                     + [t.key for t in spec.cost]))
        cmp_rows = holdout_comparison(result.holdout, hand_cid, best_cid, metrics)
        lines += ["", f"## Held-out seeds {list(spec.holdout_seeds)}", "",
                  f"Mean over the held-out seeds (hand design = `{hand_cid}`, tuned = `{best_cid}` in holdout/); "
                  "negative change = better.", "", "| scenario | metric | hand design | tuned | change |",
                  "|---|---|---|---|---|"]
        for c in cmp_rows:
            lines.append(f"| {c['scenario']} | {c['metric']} | {f(c['hand'])} | {f(c['tuned'])} | "
                         f"{'-' if c['change_pct'] is None else format(c['change_pct'], '+.1f') + ' %'} |")
        lines += ["", "Per-run rows: holdout/results.parquet; distributions: holdout/plots/."]
    return "\n".join(lines) + "\n"
