"""``timeseries.csv``: one row per controller tick, vector columns split with frame/axis suffixes."""
from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np


_SUFFIX = {"_ned_m": ("n", "e", "d"), "_ned": ("n", "e", "d"), "_wxyz": ("w", "x", "y", "z"),
           "euler_rad": ("roll", "pitch", "yaw")}


def _columns(key: str, width: int) -> list[str]:
    if key.endswith("euler_rad") and width == 3:
        stem = key[: -len("euler_rad")]
        return [f"{stem}{a}_rad" for a in ("roll", "pitch", "yaw")]
    for suffix, names in _SUFFIX.items():
        if key.endswith(suffix) and len(names) == width:
            return [f"{key}_{n}" for n in names]
    return [f"{key}_{i}" for i in range(width)]


def _table(ticks: dict[str, np.ndarray], diagnostics: dict[str, np.ndarray]) -> tuple[list[str], list[np.ndarray]]:
    names, cols = [], []
    for key, arr in list(ticks.items()) + [(f"diag_{k}", v) for k, v in diagnostics.items()]:
        a = np.asarray(arr)
        if a.ndim == 1:
            names.append(key)
            cols.append(a)
        else:
            names += _columns(key, a.shape[1])
            cols += [a[:, i] for i in range(a.shape[1])]
    return names, cols


class TimeseriesCsvWriter:
    """``timeseries.csv`` written segment by segment (a streamed run, twin/loop/recorder.py Streaming): the header
    from the first segment, then each segment's rows appended and flushed, so only one segment is in memory. The
    file is the one :func:`write_timeseries_csv` writes for the whole tables. A controller signal that first
    appears after the first segment has no column (the header is written): it is named in ``dropped``."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self._f = open(self.path, "w", newline="")
        self._w = csv.writer(self._f)
        self.names: list[str] | None = None
        self.rows = 0
        self.dropped: list[str] = []

    def append(self, ticks: dict[str, np.ndarray], diagnostics: dict[str, np.ndarray]) -> None:
        if self.names is not None:
            late = [k for k in diagnostics if f"diag_{k}" not in self.names]
            if late:
                self.dropped += [k for k in late if k not in self.dropped]
                diagnostics = {k: v for k, v in diagnostics.items() if k not in late}
        names, cols = _table(ticks, diagnostics)
        if self.names is None:
            self.names = names
            self._w.writerow(names)
        elif names != self.names:
            raise ValueError(f"timeseries.csv: a segment's columns differ from the header's ({len(names)} vs "
                             f"{len(self.names)} columns)")
        for row in np.column_stack(cols):
            self._w.writerow(["" if not math.isfinite(x) else repr(float(x)) for x in row])
        self.rows += len(cols[0]) if cols else 0
        self._f.flush()

    def close(self) -> Path:
        if not self._f.closed:
            self._f.close()
        return self.path


def write_timeseries_csv(path: Path, ticks: dict[str, np.ndarray], diagnostics: dict[str, np.ndarray]) -> None:
    """One row per controller tick; vector columns split with frame/axis suffixes (optical_axis_ned_n, ...)."""
    w = TimeseriesCsvWriter(path)
    try:
        w.append(ticks, diagnostics)
    finally:
        w.close()
