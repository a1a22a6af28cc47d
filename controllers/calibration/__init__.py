"""Self-calibration at power-on (beyond the thesis; issue 11 sec. 3 "Absolute pointing"), pure numpy/scipy.

The camera's MPU-6050 sits on the tilt body, so with the base still its accelerometer reads the specific force of
gravity turned into the sensor frame by the joints it knows (the encoders), plus its own offset and cross-axis /
scale errors. Driving the gimbal through a few poses separates the sensor-fixed errors from gravity.

* :mod:`controllers.calibration.solver`: the measurement model, its Jacobian and observability (which terms the
  poses can separate, and which no pose of this gimbal on a level base can), the Gauss-Newton least-squares fit,
  and the correction the attitude filter applies (:class:`~controllers.calibration.solver.AccelCorrection`).
* :mod:`controllers.calibration.gyro`: the gyro's sensitivity matrix (scale and cross-axis errors) from the sweep's
  joint moves (the gyro's integral over each move against the encoders' rotation), and its correction.
* :mod:`controllers.calibration.sweep`: the sweep the MCPU runs (poses, settle and averaging windows, the
  timeline), the joint moves on the TMC4361A model, and the per-pose averaging of accelerometer, gyro and encoders.

docs/calibration.md has the design, the observability argument and the measured results.
"""
