"""One scenario seed, one independent random stream per source.

Every random source of a run (the sea's wave phases and directions, the MPU-6050's per-unit errors and noise, each
encoder's noise, ...) draws from its own :class:`numpy.random.Generator`, derived from the scenario seed and the
source's name with :class:`numpy.random.SeedSequence` (``spawn_key`` = the name's CRC-32). So changing the seed
changes every source, two sources never share a stream, and adding a source does not change the others' draws.

    >>> rng = stream(7, "sea/waves")       # the same seed and name give the same stream on every machine
"""
from __future__ import annotations

import zlib

import numpy as np

#: The names of the streams in use (documentation; ``stream`` accepts any name).
STREAMS = {
    "sea/waves": "the sea's wave components (frequencies in their bins, phases, directions of a short-crested sea, "
                 "Rayleigh amplitudes, the slow yaw/sway/surge phases): scenarios/motion/boat.py, docs/sea.md",
    "imu": "the MPU-6050 (twin/sensors/imu.py): SeedSequence(seed).spawn(3), i.e. spawn keys (0,), (1,), (2,) "
           "for its unit's drawn errors, the gyro and the accelerometer noise; the named streams' keys are CRC-32s "
           "of their names, so they never coincide",
    "encoder/pan": "the pan encoder's noise: twin/sensors/encoder.py",
    "encoder/tilt": "the tilt encoder's noise: twin/sensors/encoder.py",
    "base/vibration": "the mast-top vibration's broadband frequencies and phases: scenarios/motion/vibration.py",
}


def seed_sequence(seed: int, name: str) -> np.random.SeedSequence:
    """The SeedSequence of source ``name`` under scenario ``seed`` (an integer >= 0)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed = {seed!r} is not allowed; expected an integer >= 0")
    return np.random.SeedSequence(int(seed), spawn_key=(zlib.crc32(name.encode("utf-8")),))


def derived_seed(seed: int, name: str) -> int:
    """A 63-bit integer seed for source ``name`` under scenario ``seed`` (for components that take an int seed)."""
    words = seed_sequence(seed, name).generate_state(2, dtype=np.uint32)
    return int.from_bytes(words.tobytes(), "little") & ((1 << 63) - 1)


def stream(seed: int, name: str) -> np.random.Generator:
    """The random stream of source ``name`` under scenario ``seed``."""
    return np.random.Generator(np.random.PCG64(seed_sequence(seed, name)))
