"""One physics step whose acceleration sensors read the motion the step actually produced (issue 9, part 1).

Why: MuJoCo evaluates the accelerometer inside ``mj_step`` from ``qacc`` computed *before* integration. With the
``implicitfast`` integrator (twin/plant/model.py) that ``qacc`` is the explicit one, M^-1 qfrc, while the velocity
is advanced with the implicit one, (M - h D)^-1 qfrc, D = d qfrc / d qvel (the base servos' kv, the stepper and belt
damping). The base servos' kv = 2 M w_servo (twin/plant/model.py, make_physics) makes the two differ by about
(1 + h kv / M) = 1 + 2 h w_servo = 1.31 at 25 Hz: the raw accelerometer overstated every non-gravity acceleration by
up to 31 % (base heave 0.5 m at 0.2 Hz: 0.731 m/s^2 RMS where the IMU site's motion has 0.560).

The scheme: semi-implicit Euler (MuJoCo's Euler, implicit, implicitfast) advances v1 = v0 + h a, q1 = q0 (+) h v1.
The motion of a point p(q) is known only at the steps, and its second difference about the state before the step,
(p(q1) - 2 p(q0) + p(q_-1)) / h^2 with q_-1 = q0 (-) h v0, is, by Taylor expansion at q0,

    J a  +  (v0' H v0 + v1' H v1) / 2  +  O(h^2 w^2 (w^2 + alpha) r)       (J, H: the point's Jacobian, Hessian)

with a = (v1 - v0) / h, the step's real acceleration. MuJoCo's acceleration stage computes J qacc + qvel' H qvel
(mj_rnePostConstraint from d.qacc, d.qvel and cdof_dot; the accelerometer adds w x v from d.cvel, both from d.qvel via
mj_comVel). After ``mj_step`` the kinematics (xpos, xmat, cdof, ...) still belong to q0 (docs/api_notes.md sec. 1.2),
so the step below evaluates that stage at q0 with qacc = a twice, with qvel = v0 (cvel is still mj_step's) and with
qvel = v1 (cvel recomputed), and keeps the mean of the two readings: term for term the second difference. The
remainder is the second difference's own truncation, (h w)^2 of the signal for a point turning at w (1e-6 at the
boat's 1 rad/s). Which velocity: neither alone. v0 or v1 alone leaves h a' H v, first order (2e-4 of the signal on
a slow servo-driven test model, 5e-3 on a fast one); their mean as one velocity leaves (h a)' H (h a) / 4, second
order but 200x the scheme's residue in a servo start-up transient. tests/unit/twin/test_accelerometer_dynamics.py
checks the scheme and both single velocities against the second difference of the simulated site position.

What changes in mjData: the acceleration-stage sensordata (the accelerometer; the gyro and every position/velocity
sensor keep mj_step's values, the mean of two equal numbers being exact), d.qacc (now the step's real
acceleration, so the gimbal joints' accelerations are the motion's too), d.cvel and d.cdof_dot (q0 with v1),
d.cacc, d.cfrc_int, d.cfrc_ext (the v1 evaluation). qpos, qvel, time, qacc_warmstart and hence the motion stay
exactly those of a plain ``mj_step`` (tested bit for bit). The acceleration is formed elementwise, (v1 - v0) * (1/h),
each operation exactly rounded, so the compiled kernel (twin/loop/kernel.py) reproduces it bit for bit on any CPU;
the former BLAS form, a 1x2 @ 2xnv dot, fuses multiply-adds in an order that depends on the OpenBLAS kernel (on the
project's VM the first 8 entries one way, the tail the other) and differs from it by about one rounding of qacc
(~1e-16 relative): the accelerometer's raw value by as much, below its 16-bit register's LSB by 12 orders. Cost: 2 x (mj_rnePostConstraint + mj_sensorAcc), one
mj_comVel and eight small array operations: 9.4 us per step against 4.8 us for mj_step alone on the twin's model
(2-core VM, minimum of 40 x 5000 steps), about +20 % on the twin's whole loop.
"""
from __future__ import annotations

from typing import Callable

import mujoco
import numpy as np

from controllers.core.validation import fail

#: Integrators whose step is v1 = v0 + h a, q1 = q0 (+) h v1 (semi-implicit Euler), the premise of the scheme.
_SEMI_IMPLICIT = (mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICIT,
                  mujoco.mjtIntegrator.mjINT_IMPLICITFAST)


def true_specific_force_step(m: mujoco.MjModel, d: mujoco.MjData) -> Callable[[], None]:
    """A ``step()`` that does ``mujoco.mj_step(m, d)`` and then re-evaluates the acceleration sensors from the
    step's real motion (the scheme in the module docstring).

    After ``step()``, d.sensordata of the accelerometer holds the specific force R' (a_site - g) of the site's
    simulated motion at the state before the step (time d.time - h, like every sensor after ``mj_step``).
    Everything per step is bound here once (views of d.qvel, d.qacc, d.sensordata, 1/h, scratch); the returned
    ``step`` keeps using the ``m`` and ``d`` given here.
    """
    if not isinstance(m, mujoco.MjModel) or not isinstance(d, mujoco.MjData):
        fail("true_specific_force_step", "(m, d)", (type(m).__name__, type(d).__name__),
             "a mujoco.MjModel and its MjData")
    if m.opt.integrator not in _SEMI_IMPLICIT:
        fail("true_specific_force_step", "m.opt.integrator", mujoco.mjtIntegrator(m.opt.integrator).name,
             "mjINT_EULER, mjINT_IMPLICIT or mjINT_IMPLICITFAST (semi-implicit Euler: v1 = v0 + h a, q1 = q0 + h v1)")
    inv_h = 1.0 / float(m.opt.timestep)
    qvel, qacc, sensordata = d.qvel, d.qacc, d.sensordata
    v = np.empty((2, m.nv))                   # rows: the velocity before (v0) and after (v1) the step
    v0, v1 = v[0], v[1]
    reads = np.empty((2, m.nsensordata))     # rows: the sensors of the evaluation with v0, with v1
    mean = np.array([0.5, 0.5])               # mean @ reads: their mean (position/velocity sensors: x/2 + x/2 = x)
    mj_step, com_vel, rne_post, sensor_acc = (mujoco.mj_step, mujoco.mj_comVel, mujoco.mj_rnePostConstraint,
                                              mujoco.mj_sensorAcc)

    def step() -> None:
        v0[:] = qvel
        mj_step(m, d)
        v1[:] = qvel
        np.subtract(v1, v0, out=qacc)   # (v1 - v0) / h, elementwise and exactly rounded (see above)
        np.multiply(qacc, inv_h, out=qacc)
        qvel[:] = v0             # cvel and cdof_dot are still mj_step's, from v0
        rne_post(m, d)           # cacc = sum(cdof_dot qvel + cdof qacc) down the tree (sensorAcc would reuse the old)
        sensor_acc(m, d)         # the accelerometer: R' (cacc_lin + w x v) at the site
        reads[0] = sensordata
        qvel[:] = v1             # the state is exactly mj_step's from here on
        com_vel(m, d)            # cvel, cdof_dot at q0 with v1
        rne_post(m, d)
        sensor_acc(m, d)
        reads[1] = sensordata
        np.dot(mean, reads, out=sensordata)

    return step
