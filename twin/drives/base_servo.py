"""Make the 6-DOF base follow its prescribed trajectory physically.

Joint coordinates of the base are (north, east, down, yaw, pitch, roll) (twin/plant/model.py), so a trajectory's NED
position and aerospace Euler angles map onto them one to one. Each joint has a stiff position servo (integrated
implicitly by MuJoCo); the generalized force that the trajectory needs is fed forward through ``qfrc_applied``:
    f_ff = M_bb qacc_ref + qfrc_bias_b + kv qvel_ref
(inverse dynamics of the base block; kv qvel_ref turns the servo's damping into damping of the velocity *error*).
The servo then only removes the small residual, so the base pose error stays far below 1e-4 m / 1e-4 rad.
"""
from __future__ import annotations

import mujoco
import numpy as np

from twin.plant.model import BASE_JOINTS


def base_refs(motion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q_ref, qd_ref, qdd_ref), each (N, 6), from a BaseMotion: (n, e, d, yaw, pitch, roll) order."""
    order = [2, 1, 0]   # euler is (roll, pitch, yaw)
    q = np.concatenate([motion.pos_ned_m, motion.euler_rad[:, order]], axis=1)
    qd = np.concatenate([motion.vel_ned_m_s, motion.euler_rate_rad_s[:, order]], axis=1)
    qdd = np.concatenate([motion.acc_ned_m_s2, motion.euler_acc_rad_s2[:, order]], axis=1)
    for name, arr in (("position/angle", q), ("velocity", qd), ("acceleration", qdd)):
        if not np.isfinite(arr).all():
            raise ValueError(f"the base trajectory returned a non-finite {name} (NaN or inf); check its parameters")
    return q, qd, qdd


class BaseDrive:
    """Feed-forward + servo targets for the base joints, computed once per controller tick (vectorized)."""

    def __init__(self, physics):
        m = physics.model
        self.dofs = np.array([m.jnt_dofadr[m.name2id(j, "joint")] for j in BASE_JOINTS])
        self.qpos_adr = np.array([m.jnt_qposadr[m.name2id(j, "joint")] for j in BASE_JOINTS])
        self.act = np.array([m.name2id(f"{j}_servo", "actuator") for j in BASE_JOINTS])
        self.kv = -m.actuator_biasprm[self.act, 2].copy()
        self._M = np.zeros((m.nv, m.nv))
        self._ix = np.ix_(self.dofs, self.dofs)
        self._m, self._d = physics.model.ptr, physics.data.ptr
        self._bias = physics.data.ptr.qfrc_bias            # a view into mjData, taken once

    def feedforward(self, qd_ref: np.ndarray, qdd_ref: np.ndarray) -> np.ndarray:
        """(N, 6) generalized forces for the base dofs, with M and the bias force taken at the current state.

        The product M_bb qdd_ref is summed in a fixed order, term l = 0 .. 5 one after the other (elementwise numpy,
        no BLAS: BLAS fuses and orders its multiply-adds by CPU kernel), so the compiled loop that does the same for
        a block of ticks (twin/loop/kernel.py ``base_feedforward``) gives the same bits (docs/speed.md)."""
        M_bb = self.mass_matrix()[self._ix]
        acc = qdd_ref[:, 0:1] * M_bb[:, 0]
        for col in range(1, 6):
            acc = acc + qdd_ref[:, col:col + 1] * M_bb[:, col]
        return (acc + self._bias[self.dofs]) + qd_ref * self.kv

    @property
    def qfrc_bias(self) -> np.ndarray:
        """mjData's bias force (all dofs; a view, current after the last step's forward pass)."""
        return self._bias

    def mass_matrix(self) -> np.ndarray:
        """The whole (nv, nv) joint-space mass matrix at the current state (mj_fullM into a buffer kept here)."""
        mujoco.mj_fullM(self._m, self._d, self._M)
        return self._M
