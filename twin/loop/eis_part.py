"""The EIS as a part of the loop: the MCPU's frame-rate electronic image stabilization (controllers/eis/eis.py).

Fed by construction with the MCPU's inputs only: at every controller tick, :meth:`EisPart.tick` receives exactly
what the controller receives (the IMU chunk read from the FIFO, the latest encoder reading, the tick's time) and
runs :meth:`controllers.eis.Eis.update` for every video frame whose newest usable gyro sample
(t_k - gyro_latency_s) has been read by then. It never sees the physics, the truth or the recorder's tables.
With a mid-ranging controller (``controller.mid_ranging``) the latest crop's joint offset goes to the controller
(``controller.eis_feedback(pan_rad, tilt_rad)``) before the controller's step of the same tick.

Records, one row per frame (``result.eis`` of twin/run.py; sensor pixels with the origin at the sensor centre,
+x right, +y down; roll positive counter-clockwise in the image)::

    eis_frame_t_s (F,)            mid-exposure time of the frame [s]
    eis_shift_wide_px (F, 2)      the crop centre on the sensor at wide zoom (x, y) [px]
    eis_shift_tele_px (F, 2)      the same at tele zoom
    eis_roll_rad (F,)             the crop's rotation [rad]
    eis_saturated (F, 2)          the request did not fit the margin, (wide, tele) (1.0 / 0.0)
    eis_margin_used (F, 2)        m*/m of the request, (wide, tele) (> 1: saturated)
    eis_angles_rad (F, 2)         the crop's request (horizontal, vertical) after centring [rad]
    eis_ready (F,)                1.0 once the EIS's attitude filter has calibrated
"""
from __future__ import annotations

import math

import numpy as np

from controllers.core.interface import EncoderReading, ImuChunk
from controllers.eis.eis import ZOOMS, Eis, EisSettings


class EisPart:
    """One :class:`~controllers.eis.Eis` on the MCPU's inputs; its per-frame records."""

    def __init__(self, settings: EisSettings, feedback=None, start_s: float = 0.0):
        self.eis = Eis(settings)
        self.settings = settings
        self.feedback = feedback                     # controller.eis_feedback of a mid-ranging controller, or None
        # the EIS powers on at start_s (after a controller's power-on sweep: its own filter needs a still start)
        self.start_s = float(start_s)
        self.k = max(0, math.ceil((self.start_s - settings.frame_offset_s) * settings.fps - 1e-9))
        self._rows: list[tuple] = []

    def tick(self, imu: ImuChunk, encoders: EncoderReading, t_s: float) -> None:
        """Every frame whose gyro cut-off t_k - gyro_latency_s has passed by this tick's FIFO read."""
        s, chunk = self.settings, imu
        if t_s < self.start_s:
            return
        crop = None
        while s.frame_time_s(self.k) - s.gyro_latency_s <= t_s + 1e-12:
            crop = self.eis.update(s.frame_time_s(self.k), chunk, encoders)
            chunk = None
            self.k += 1
            self._rows.append((crop.t_s, crop.shift_px["wide"], crop.shift_px["tele"], crop.roll_rad,
                               [float(crop.saturated[z]) for z in ZOOMS], [crop.margin_used[z] for z in ZOOMS],
                               crop.angles_rad, float(crop.ready)))
        if chunk is not None:
            self.eis.add_imu(chunk)
        if crop is not None and self.feedback is not None:
            self.feedback(*crop.joint_offset_rad)

    def records(self) -> dict[str, np.ndarray]:
        r = self._rows
        col = lambda i, w=None: (np.array([x[i] for x in r], dtype=float).reshape(-1, w) if w  # noqa: E731
                                 else np.array([x[i] for x in r], dtype=float))
        return {"eis_frame_t_s": col(0), "eis_shift_wide_px": col(1, 2), "eis_shift_tele_px": col(2, 2),
                "eis_roll_rad": col(3), "eis_saturated": col(4, 2), "eis_margin_used": col(5, 2),
                "eis_angles_rad": col(6, 2), "eis_ready": col(7)}
