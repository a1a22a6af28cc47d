"""The EIS (twin/loop/eis_part.py, controllers/eis) and the video's third panel (twin/outputs/video.py) read the
per-frame crop the same way: the crop's shift follows the content's true motion on the sensor (so the cropped
picture stands still). Checked on a real run against the true attitude, not against either module's own numbers."""
from __future__ import annotations

import numpy as np

import twin.run as tr
from twin.outputs.video import _eis_at, _per_frame_px


def test_the_crop_shift_follows_the_true_content_motion():
    r = tr.run("boat-abeam", "predictive", duration_s=12.0, seed=0, baseline=False, eis=True,
               overrides={"controller.calibration.enabled": False})
    t = np.asarray(r.eis["eis_frame_t_s"], dtype=float)
    keep = (t > 5.0) & np.asarray(r.eis["eis_ready"], dtype=bool)   # the EIS' filter has converged
    hfov = np.radians(2.36)  # the tele lens (twin/sensors/camera.py, the image-motion metric)
    content = _per_frame_px(t, r.fine, hfov)[1:][keep[1:]]              # true motion between frames [sensor px]
    shift, _ = _eis_at(r.eis, t, "tele")
    d_shift = np.diff(shift, axis=0)[keep[1:]]
    sat = np.asarray(r.eis["eis_saturated"], dtype=bool)[:, 1][1:][keep[1:]]          # the tele crop
    resid = content - d_shift
    rms = lambda x: float(np.sqrt(np.mean(np.sum(x[~sat] ** 2, axis=1))))  # noqa: E731
    assert (~sat).sum() > 100, (~sat).sum()
    # the crop removes part of the motion (measured 1.26 of 1.66 px); read with the opposite sign, the residual is
    # about twice the motion (3.55 px)
    assert rms(resid) < 0.85 * rms(content), (rms(resid), rms(content))
    assert rms(content + d_shift) > 1.5 * rms(content)
