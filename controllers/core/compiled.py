"""Optional compilation of a controller's inner loop (numba), for the twin; a camera build without numba runs Python.

A loop compiled here is written operation for operation as the Python it stands for, and its test compares the two
bit for bit (controllers/models/tmc4361a.py ``_eval_ahead_loop``, controllers/estimation/attitude.py
``_complementary_loop``). ``PTZ_TWIN_KERNEL=python`` (read at import) selects the Python everywhere.
"""
from __future__ import annotations

import os
from typing import Callable


def compiled_or_none(fn: Callable) -> Callable | None:
    """numba's ``njit(cache=True)`` of ``fn`` when numba is installed (the twin's dependency) and PTZ_TWIN_KERNEL is not
    "python", else None (the caller runs its Python)."""
    if os.environ.get("PTZ_TWIN_KERNEL", "numba") == "python":
        return None
    try:
        from numba import njit
    except ImportError:                           # pragma: no cover - numba is a dependency of the project
        return None
    return njit(cache=True)(fn)
