"""Headless test session, and the test tiers.

The folders are the tiers: ``tests/unit`` (one module against closed forms or an independent oracle, no full run),
``tests/integration`` (the twin's loop, the CLI, the outputs), ``tests/regression`` (whole scenarios against the
performance targets and the thesis' figures; marked ``slow``). ``make test`` runs all three; ``make test-fast`` the
first two (``-m "not slow"``). MuJoCo's offscreen rendering uses EGL, chosen before anything imports mujoco.
"""
import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("CI", "1")          # rerun CLI analytics off

_TIERS = {"unit": "unit", "integration": "integration", "regression": "slow"}


def pytest_collection_modifyitems(config, items):
    root = Path(__file__).resolve().parent
    for item in items:
        try:
            tier = Path(item.fspath).resolve().relative_to(root).parts[0]
        except ValueError:
            continue
        if tier in _TIERS:
            item.add_marker(getattr(pytest.mark, _TIERS[tier]))


#: the boat of scenarios/boat.toml (sea state 4, beam seas) with a 2.5 s still start and a 2 s fade-in, so that a
#: fault can start at 6.5 s: the faults' survival tests and the faults matrix (tests/regression) share it
SHORT_BOAT_TOML = """description = "boat, short still start (tests)"
duration_s = 12.0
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


@pytest.fixture(scope="session")
def short_boat(tmp_path_factory) -> str:
    """Path of :data:`SHORT_BOAT_TOML` written once per session."""
    p = tmp_path_factory.mktemp("short-boat") / "short-boat.toml"
    p.write_text(SHORT_BOAT_TOML)
    return str(p)
