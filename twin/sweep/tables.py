"""A sweep's tables and plots, rebuilt from its ``runs/*.json`` rows (each file written to a temporary name first).

- ``results.parquet`` (and ``results.csv``): one row per run: ``run_id, config_id, scenario, controller, seed,
  duration_s, status, error``, the configuration's varied keys as ``param.<dotted key>``, ``warnings`` (the run's
  warnings: a list of strings in the parquet file, joined by " | " in the CSV), then every numeric figure as its
  dotted key (``los_error_deg.rms``, ``image_motion_px.tele.rms``, ``saturated_fraction.pan``, ...): one column per
  name of twin/evaluation/metrics.py ``run_metric_names``, whether or not a run has a value.
- ``aggregate.parquet`` (and ``.csv``): one row per (scenario, controller, configuration, metric) with a value:
  n, mean, median, p05, p95, min, max over the seeds (finished, stable runs only). Metrics only: the settings
  (:func:`settings`: transient_s, wall_s, placement.*, ...) are not summarised, and a metric no run of a group has
  (n = 0) has no row.
- ``summary.md``: the spec's headline metrics, median and p95 per configuration (named by its parameter values and
  its id), the runs' warnings, and the configurations' values.
- ``plots/<metric>.png``: per scenario, the distribution over seeds of each (controller, configuration).
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from twin.sweep.runner import ID_COLUMNS, atomic_path, atomic_write_text

AGG_STATS = ("n", "mean", "median", "p05", "p95", "min", "max")
#: the row's text column beside the id columns: the run's warnings
WARNINGS = "warnings"


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _param_text(v: Any) -> str:
    return json.dumps(list(v)) if isinstance(v, (list, tuple)) else (v if isinstance(v, str) else json.dumps(v))


def settings() -> frozenset[str]:
    """The numeric columns that describe a run rather than measure it (run_metric_names' settings: transient_s,
    the video's fps and width, base_seed, wall_s, realtime_factor, placement.*, eis.*)."""
    from twin.evaluation.metrics import run_metric_names
    every = set(run_metric_names(baseline=True, eis=True))
    return frozenset(every - set(run_metric_names(baseline=True, eis=True, settings=False)))


def _warnings_of(r: dict[str, Any]) -> list[str]:
    w = r.get(WARNINGS)
    return [] if not w else [w] if isinstance(w, str) else [str(x) for x in w]


def columns(rows: Sequence[dict[str, Any]]) -> dict[str, list[Any]]:
    """Rows -> ordered columns: the id columns, ``param.*`` (numbers as floats, booleans as booleans, anything else
    as text), ``warnings`` (lists of strings), then the metrics sorted by key (floats; None where a run has no
    value)."""
    keys: dict[str, None] = {}
    for r in rows:
        keys.update(dict.fromkeys(r))
    params = [k for k in keys if k.startswith("param.")]
    metrics = sorted(k for k in keys if k not in ID_COLUMNS and k != WARNINGS and not k.startswith("param."))
    out: dict[str, list[Any]] = {}
    for k in ID_COLUMNS:
        out[k] = [r.get(k) for r in rows]
    for k in params:
        vals = [r.get(k) for r in rows]
        present = [v for v in vals if v is not None]
        if present and all(_is_num(v) for v in present):
            out[k] = [None if v is None else float(v) for v in vals]
        elif present and all(isinstance(v, bool) for v in present):
            out[k] = vals
        else:
            out[k] = [None if v is None else _param_text(v) for v in vals]
    out[WARNINGS] = [_warnings_of(r) for r in rows]
    for k in metrics:
        out[k] = [None if r.get(k) is None else float(r[k]) for r in rows]
    return out


def _write_parquet(path: Path, cols: dict[str, list[Any]]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq
    types = {"seed": pa.int64(), "duration_s": pa.float64(), "n": pa.int64()}
    arrays = {}
    for k, v in cols.items():
        if k in types:
            arrays[k] = pa.array(v, type=types[k])
        elif k == WARNINGS:
            arrays[k] = pa.array(v, type=pa.list_(pa.string()))
        elif k in ID_COLUMNS or (v and all(x is None or isinstance(x, str) for x in v)):
            arrays[k] = pa.array(v, type=pa.string())
        elif v and all(x is None or isinstance(x, bool) for x in v) and any(x is not None for x in v):
            arrays[k] = pa.array(v, type=pa.bool_())
        else:
            arrays[k] = pa.array(v, type=pa.float64())
    with atomic_path(path) as tmp:
        pq.write_table(pa.table(arrays), tmp)


def _write_csv(path: Path, cols: dict[str, list[Any]]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    n = len(next(iter(cols.values()))) if cols else 0
    for i in range(n):
        w.writerow(["" if c[i] is None else (repr(c[i]) if isinstance(c[i], float) else
                                             " | ".join(c[i]) if isinstance(c[i], list) else c[i])
                    for c in cols.values()])
    with atomic_path(path) as tmp:
        tmp.write_text(buf.getvalue())


def write_text(path: Path, text: str) -> None:
    atomic_write_text(path, text)


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """``results.parquet`` -> rows (dicts), for a reader that has no pandas."""
    import pyarrow.parquet as pq
    return pq.read_table(path).to_pylist()


def write_results(out: Path, rows: Sequence[dict[str, Any]]) -> dict[str, Path]:
    cols = columns(rows)
    paths = {"results": out / "results.parquet", "results_csv": out / "results.csv"}
    _write_parquet(paths["results"], cols)
    _write_csv(paths["results_csv"], cols)
    return paths


def metric_keys(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The numeric columns of the rows (metrics and settings)."""
    return [k for k in columns(rows) if k not in ID_COLUMNS and k != WARNINGS and not k.startswith("param.")]


def _has_value(rows: Sequence[dict[str, Any]], key: str) -> bool:
    return any(r.get("status") == "ok" and _is_num(r.get(key)) and math.isfinite(r[key]) for r in rows)


def groups(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str, str], list[dict[str, Any]]]:
    """(scenario, controller, config_id) -> its rows, in first-appearance order."""
    g: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        g.setdefault((r["scenario"], r["controller"], r["config_id"]), []).append(r)
    return g


def stats(values: Iterable[float]) -> dict[str, float | int | None]:
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"n": 0, **{k: None for k in AGG_STATS[1:]}}
    return {"n": int(v.size), "mean": float(v.mean()), "median": float(np.median(v)),
            "p05": float(np.percentile(v, 5)), "p95": float(np.percentile(v, 95)), "min": float(v.min()),
            "max": float(v.max())}


def aggregate(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (scenario, controller, configuration, metric) over the configuration's stable runs: metrics
    only (not the :func:`settings`), and only where at least one run has a value (no n = 0 rows)."""
    skip = settings()
    keys = [k for k in metric_keys(rows) if k not in skip]
    out = []
    for (sc, ctrl, cid), rs in groups(rows).items():
        ok = [r for r in rs if r.get("status") == "ok"]
        params = {k: v for k, v in rs[0].items() if k.startswith("param.")}
        for k in keys:
            st = stats(r.get(k) for r in ok)
            if st["n"]:
                out.append({"scenario": sc, "controller": ctrl, "config_id": cid, "runs": len(rs),
                            "unstable": len(rs) - len(ok), **params, "metric": k, **st})
    return out


def write_aggregate(out: Path, rows: Sequence[dict[str, Any]]) -> dict[str, Path]:
    agg = aggregate(rows)
    keys: dict[str, None] = dict.fromkeys(("scenario", "controller", "config_id", "runs", "unstable"))
    for r in rows:
        keys.update(dict.fromkeys(k for k in r if k.startswith("param.")))
    keys.update(dict.fromkeys(("metric",) + AGG_STATS))     # the layout even without a row (every run unstable)
    cols = {k: [a.get(k) for a in agg] for k in keys}
    for k in ("runs", "unstable"):
        cols[k] = [int(x) for x in cols[k]]
    paths = {"aggregate": out / "aggregate.parquet", "aggregate_csv": out / "aggregate.csv"}
    import pyarrow as pa
    import pyarrow.parquet as pq
    arrays = {}
    for k, v in cols.items():
        if k in ("scenario", "controller", "config_id", "metric"):
            arrays[k] = pa.array(v, type=pa.string())
        elif k in ("runs", "unstable", "n"):
            arrays[k] = pa.array(v, type=pa.int64())
        elif k.startswith("param.") and not all(x is None or _is_num(x) for x in v):
            arrays[k] = pa.array([None if x is None else str(x) for x in v], type=pa.string())
        else:
            arrays[k] = pa.array(v, type=pa.float64())
    with atomic_path(paths["aggregate"]) as tmp:
        pq.write_table(pa.table(arrays), tmp)
    _write_csv(paths["aggregate_csv"], cols)
    return paths


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.4g}"


def _value_text(v: Any) -> str:
    return f"{v:.4g}" if _is_num(v) else _param_text(v)


def _short_keys(keys: Sequence[str]) -> dict[str, str]:
    """Each dotted key's shortest tail that no other key ends with (``controller.pan_pid.gains.ti_s`` and
    ``controller.tilt_pid.gains.ti_s`` -> ``pan_pid.gains.ti_s``, ``tilt_pid.gains.ti_s``)."""
    out = {}
    for k in keys:
        parts = k.split(".")
        for n in range(1, len(parts) + 1):
            tail = ".".join(parts[-n:])
            if not any(o != k and (o == tail or o.endswith("." + tail)) for o in keys):
                break
        out[k] = tail
    return out


def config_labels(rows: Sequence[dict[str, Any]], sep: str = ", ") -> dict[str, str]:
    """config_id -> its varied parameters' values and its id (``kind = kalman (c32f80ac9)``; with ``sep`` a newline,
    one line each and the id last); a configuration without values (a hold run, which drops the controller's keys)
    is its id alone."""
    keys = list(dict.fromkeys(k for r in rows for k in r if k.startswith("param.")))
    short = _short_keys([k[len("param."):] for k in keys])
    out: dict[str, str] = {}
    for r in rows:
        cid = r["config_id"]
        if cid in out:
            continue
        vals = [f"{short[k[len('param.'):]]} = {_value_text(r[k])}" for k in keys if r.get(k) is not None]
        out[cid] = (sep.join(vals + [cid]) if sep == "\n" else f"{sep.join(vals)} ({cid})") if vals else cid
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def summary_markdown(rows: Sequence[dict[str, Any]], metrics: Sequence[str], title: str = "Sweep") -> str:
    """Headline metrics, median (p95) over the seeds, per (scenario, controller, configuration); the runs'
    warnings; the configurations' values. A headline metric that no run has a value of is said so (and has no
    plot)."""
    g = groups(rows)
    labels = config_labels(rows)
    warned = [r for r in rows if _warnings_of(r)]
    lines = [f"# {title}", "", f"{len(rows)} runs, {len(g)} (scenario, controller, configuration) groups; "
             "each cell is the median over the seeds (p95 in brackets); unstable runs are counted, not averaged; "
             f"{len(warned)} run(s) with warnings.",
             "", "| scenario | controller | config | runs | unstable | warned | " + " | ".join(metrics) + " |",
             "|---|---|---|---|---|---|" + "---|" * len(metrics)]
    for (sc, ctrl, cid), rs in g.items():
        ok = [r for r in rs if r.get("status") == "ok"]
        cells = []
        for m in metrics:
            st = stats(r.get(m) for r in ok)
            cells.append(f"{_fmt(st['median'])} ({_fmt(st['p95'])})")
        lines.append(f"| {sc} | {ctrl} | {_cell(labels[cid])} | {len(rs)} | {len(rs) - len(ok)} | "
                     f"{sum(bool(_warnings_of(r)) for r in rs)} | " + " | ".join(cells) + " |")
    empty = [m for m in metrics if not _has_value(rows, m)]
    if empty:
        lines += ["", f"No stable run has a value of {', '.join(empty)} (a '-' column, no plot): e.g. "
                  "attenuation_db needs a hold baseline (none for the hold controller, a still base or an "
                  "experiment), saturated_fraction a controller with a rate limit; see each run's warnings."]
    if warned:
        seen: dict[str, list[str]] = {}
        for r in warned:
            for w in _warnings_of(r):
                seen.setdefault(w, []).append(f"{r['scenario']} {r['controller']} s{r['seed']}")
        lines += ["", "## Warnings", "", f"| {len(warned)} of {len(rows)} runs had warnings | warning |", "|---|---|"]
        for w, who in list(seen.items())[:20]:
            lines.append(f"| {len(who)}: {_cell(', '.join(who[:4]) + (' ...' if len(who) > 4 else ''))} | "
                         f"{_cell(w)} |")
        if len(seen) > 20:
            lines.append(f"| | ... {len(seen) - 20} more distinct warnings: results.parquet's warnings column |")
    configs: dict[str, dict[str, Any]] = {}
    for r in rows:
        configs.setdefault(r["config_id"], {k[len("param."):]: v for k, v in r.items() if k.startswith("param.")})
    if any(configs.values()):
        lines += ["", "## Configurations", "", "| config | " + " | ".join(next(iter(configs.values()))) + " |",
                  "|---|" + "---|" * len(next(iter(configs.values())))]
        for cid, p in configs.items():
            lines.append(f"| {cid} | " + " | ".join("-" if v is None else _param_text(v) if not _is_num(v)
                                                     else f"{v:.6g}" for v in p.values()) + " |")
    return "\n".join(lines) + "\n"


def write_plots(out: Path, rows: Sequence[dict[str, Any]], metrics: Sequence[str]) -> list[Path]:
    """plots/<metric>.png: one panel per scenario, one box (with its seeds as dots) per (controller, configuration),
    labelled with the configuration's parameter values and id; a metric no stable run has a value of has none."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    folder = out / "plots"
    folder.mkdir(parents=True, exist_ok=True)
    g = groups(rows)
    labels = config_labels(rows, sep="\n")
    scenarios = list(dict.fromkeys(k[0] for k in g))
    written = []
    for m in metrics:
        if not _has_value(rows, m):
            continue
        fig, axes = plt.subplots(1, len(scenarios), figsize=(max(5.0, 1.0 + 1.6 * len(g) / len(scenarios)) *
                                                             len(scenarios), 4.8), squeeze=False)
        for ax, sc in zip(axes[0], scenarios):
            names, data = [], []
            for (s, ctrl, cid), rs in g.items():
                d = [r[m] for r in rs if r.get("status") == "ok" and r.get(m) is not None]
                if s == sc and d:           # a group without a value of m (the hold's attenuation) has no box
                    names.append(f"{ctrl}\n{labels[cid]}")
                    data.append(d)
            pos = np.arange(1, len(data) + 1)
            ax.boxplot([d if d else [np.nan] for d in data], positions=pos, widths=0.5, showfliers=False)
            for x, d in zip(pos, data):
                ax.plot(np.full(len(d), x) + np.linspace(-0.12, 0.12, len(d)) if len(d) > 1 else [x] * len(d), d,
                        "o", ms=3, alpha=0.6)
            ax.set_xticks(pos, names, fontsize=7, rotation=30 if len(names) > 4 else 0)
            ax.set_title(sc, fontsize=9)
            ax.grid(alpha=0.3, axis="y")
        axes[0][0].set_ylabel(m)
        fig.suptitle(f"{m}: distribution over seeds per configuration", fontsize=10)
        fig.tight_layout()
        path = folder / f"{m.replace('/', '_')}.png"
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=90, format="png")
        plt.close(fig)
        written.append(path)
    return written


def write_all(out: Path, rows: Sequence[dict[str, Any]], metrics: Sequence[str], title: str = "Sweep",
              plots: bool = True) -> dict[str, Path]:
    paths = write_results(out, rows)
    paths.update(write_aggregate(out, rows))
    paths["summary"] = out / "summary.md"
    write_text(paths["summary"], summary_markdown(rows, metrics, title))
    if plots:
        for p in write_plots(out, rows, metrics):
            paths[f"plot:{p.stem}"] = p
    return paths
