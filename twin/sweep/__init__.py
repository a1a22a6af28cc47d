"""Sweeps and tuning over the twin: ``ptz-twin sweep SPEC.toml`` and ``ptz-twin tune SPEC.toml`` (docs/sweeps.md).

- :mod:`twin.sweep.spec`: the frozen, validated sweep and tune specs loaded from TOML (errors name the file and key).
- :mod:`twin.sweep.runner`: the tasks of a sweep (hold baselines once per scenario/seed/twin overrides, then the
  runs), executed on local processes or on Ray behind one interface, one file per finished run (resumable).
- :mod:`twin.sweep.tables`: the results table (``results.parquet``), aggregate tables, summary and plots.
- :mod:`twin.sweep.tune`: an Optuna study over controller parameters with a declared cost; best overrides TOML,
  convergence plot and a held-out evaluation against the hand design.

Every file in an output folder is written to a temporary name and renamed, so an interrupted sweep or study leaves
no half-written file and resumes where it stopped.
"""
