"""The per-physics-step kernel compiled with numba: one tick's substeps without the Python interpreter.

What runs per physics step (twin/loop/schedule.py, "substeps") is the same as the reference
:meth:`twin.loop.twin.Twin._substeps_python`, operation for operation:

    base servo targets and feed-forward -> both steppers' torques (twin/drives/stepper.py, the load-angle or the
    electrical model, slip bookkeeping) -> every n_truth: mj_kinematics and the truth poses -> the one physics step
    with the accelerometer re-evaluated from the step's real motion (twin/sensors/specific_force.py) -> the raw
    gyro/accel sample -> every n_enc: the encoder instant (time and the true joint angles, quantized by the
    Python encoders after the call, which is where their random streams live).

libmujoco is called through its C entry points (the addresses of ``mj_step``, ``mj_kinematics``, ``mj_comVel``,
``mj_rnePostConstraint``, ``mj_sensorAcc``, passed in as integers) on ``MjModel._address`` / ``MjData._address``,
and the mjData arrays (``ctrl``, ``qpos``, ``sensordata``, ...) are the numpy views the bindings hand out, so the
kernel writes where MuJoCo reads. The call goes through a tiny LLVM intrinsic (an integer cast to a C function
pointer), not a ctypes object baked into the function, so ``cache=True`` can keep the machine code on disk
(``__pycache__`` next to this file): the first call in a fresh checkout compiles (a few seconds, docs/speed.md),
later processes load it.

Floating point: the kernel's arithmetic is written in the reference path's order and numba emits no fused
multiply-add without fastmath (LLVM contracts only with the ``contract`` flag), so the two paths agree bit for bit
(tests/unit/twin/test_kernel_equivalence.py). ``math.sin``/``math.cos`` are the C library's in both.
"""
from __future__ import annotations

import ctypes
import math
import os

import mujoco
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

# ------------------------------------------------------------------ libmujoco's entry points
_ENTRY_POINTS = ("mj_step", "mj_kinematics", "mj_comVel", "mj_rnePostConstraint", "mj_sensorAcc", "mj_fullM")
F_STEP, F_KINEMATICS, F_COMVEL, F_RNEPOST, F_SENSORACC, F_FULLM = range(len(_ENTRY_POINTS))


def _libmujoco() -> ctypes.CDLL:
    """The libmujoco the bindings loaded (same file, so dlopen returns the same, already mapped library)."""
    pkg = os.path.dirname(mujoco.__file__)
    names = sorted(n for n in os.listdir(pkg) if n.startswith("libmujoco.so"))
    if not names:
        raise RuntimeError(f"no libmujoco.so* beside the mujoco package in {pkg}; the compiled kernel needs it "
                           "(use the reference kernel: TwinConfig(kernel='python'))")
    return ctypes.CDLL(os.path.join(pkg, names[-1]))


_FN: np.ndarray | None = None


def entry_points() -> np.ndarray:
    """int64 addresses of the libmujoco functions the kernel calls, in the F_* order."""
    global _FN
    if _FN is None:
        lib = _libmujoco()
        _FN = np.array([ctypes.cast(getattr(lib, n), ctypes.c_void_p).value for n in _ENTRY_POINTS], dtype=np.int64)
    return _FN


@intrinsic
def _call_md(typingctx, fn_addr, m_addr, d_addr):
    """Call ``void f(const mjModel*, mjData*)`` at address fn_addr."""
    sig = types.void(types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        fa, ma, da = args
        vp = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [vp, vp])
        fptr = builder.inttoptr(fa, fnty.as_pointer())
        builder.call(fptr, [builder.inttoptr(ma, vp), builder.inttoptr(da, vp)])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _call_mdp(typingctx, fn_addr, m_addr, d_addr, p_addr):
    """Call ``void f(const mjModel*, const mjData*, mjtNum*)`` at address fn_addr (mj_fullM, MuJoCo >= 3.3)."""
    sig = types.void(types.int64, types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        fa, ma, da, pa = args
        vp = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [vp, vp, vp])
        fptr = builder.inttoptr(fa, fnty.as_pointer())
        builder.call(fptr, [builder.inttoptr(ma, vp), builder.inttoptr(da, vp), builder.inttoptr(pa, vp)])
        return context.get_dummy_value()

    return sig, codegen


# ------------------------------------------------------------------ the base servo's feed-forward (twin/drives/base_servo.py)
@njit(cache=True)
def base_feedforward(M, dof0, bias, qd, qdd, kv, out, k0, k1):
    """BaseDrive.feedforward for rows k0 .. k1-1, in its order: out[k, i] = ((qdd[k, 0] M[i, 0] + qdd[k, 1] M[i, 1]
    + ... + qdd[k, 5] M[i, 5]) + bias[i]) + qd[k, i] kv[i], M and bias over the base's six consecutive dofs."""
    for k in range(k0, k1):
        for i in range(6):
            r = dof0 + i
            acc = qdd[k, 0] * M[r, dof0]
            for c in range(1, 6):
                acc = acc + qdd[k, c] * M[r, dof0 + c]
            out[k, i] = (acc + bias[r]) + qd[k, i] * kv[i]


# ------------------------------------------------------------------ the stepper (twin/drives/stepper.py), same math
# the rows' layouts (AxisDrive.kernel_params / kernel_state) belong to the drive
from twin.drives.stepper import (N_PARAMS, N_STATE, P_ANL, P_APOS, P_CEMF, P_DECAY, P_DT, P_ELECTRICAL,  # noqa: E402,F401
                                 P_GAIN, P_IDEAL, P_ISET, P_KM, P_KP, P_NSUB, P_Q, P_SLIP_PERIOD, P_TEETH, P_THOLD,
                                 P_V, P_VMAX, P_WCORNER, S_HAS_PREV, S_IA, S_IB, S_LOST, S_PREV_CMD, S_PREV_ROT,
                                 S_SLIP)


@njit(cache=True)
def _electrical_torque(p, s, cmd_rad, rotor_rad):
    """AxisDrive._electrical_torque (eqs 6.1-6.3), line for line."""
    nr = p[P_TEETH]
    if s[S_HAS_PREV] == 0.0:
        prev_cmd, prev_rot = cmd_rad, rotor_rad
    else:
        prev_cmd, prev_rot = s[S_PREV_CMD], s[S_PREV_ROT]
    s[S_HAS_PREV], s[S_PREV_CMD], s[S_PREV_ROT] = 1.0, cmd_rad, rotor_rad
    n = int(p[P_NSUB])
    km_w = p[P_KM] * (rotor_rad - prev_rot) / p[P_DT]
    dc, dr = nr * (cmd_rad - prev_cmd) / n, nr * (rotor_rad - prev_rot) / n
    cdc, sdc, cdr, sdr = math.cos(dc), math.sin(dc), math.cos(dr), math.sin(dr)
    pc, pr = nr * prev_cmd + dc, nr * prev_rot + 0.5 * dr
    cc, sc, cr, sr = math.cos(pc), math.sin(pc), math.cos(pr), math.sin(pr)
    ia, ib, a, k, vm, i_set = s[S_IA], s[S_IB], p[P_DECAY], p[P_GAIN], p[P_VMAX], p[P_ISET]
    for _ in range(n):
        e_a, e_b = -km_w * sr, km_w * cr
        v = (i_set * cc - a * ia) / k + e_a
        v = vm if v > vm else (-vm if v < -vm else v)
        ia = a * ia + k * (v - e_a)
        v = (i_set * sc - a * ib) / k + e_b
        v = vm if v > vm else (-vm if v < -vm else v)
        ib = a * ib + k * (v - e_b)
        cc, sc = cc * cdc - sc * sdc, sc * cdc + cc * sdc
        cr, sr = cr * cdr - sr * sdr, sr * cdr + cr * sdr
    s[S_IA], s[S_IB] = ia, ib
    th = nr * rotor_rad
    return p[P_KM] * (-ia * math.sin(th) + ib * math.cos(th))


@njit(cache=True)
def _actuate(p, s, cmd_rad, cmd_rate, ctrl, qpos, qvel):
    """AxisDrive.actuate + nonlinear_torque, line for line."""
    q, v, a_pos, a_nl = int(p[P_Q]), int(p[P_V]), int(p[P_APOS]), int(p[P_ANL])
    if p[P_IDEAL] != 0.0:
        qpos[q], qvel[v] = cmd_rad, cmd_rate
        ctrl[a_pos] = qpos[q]
        ctrl[a_nl] = 0.0
        return
    rotor, rotor_rate = qpos[q], qvel[v]
    delta = cmd_rad - rotor - s[S_SLIP]
    e = p[P_TEETH] * delta
    if e > math.pi or e < -math.pi:
        n = round(e / (2 * math.pi))
        s[S_SLIP] += n * p[P_SLIP_PERIOD]
        s[S_LOST] += 4 * abs(n)
        delta -= n * p[P_SLIP_PERIOD]
        e = p[P_TEETH] * delta
    if p[P_ELECTRICAL] != 0.0:
        torque = _electrical_torque(p, s, cmd_rad, rotor) - p[P_KP] * delta + p[P_CEMF] * cmd_rate
    else:
        w = abs(rotor_rate)
        t_max = p[P_THOLD] if w <= p[P_WCORNER] else p[P_THOLD] * p[P_WCORNER] / w
        torque = t_max * math.sin(e) - p[P_KP] * delta + p[P_CEMF] * cmd_rate
    ctrl[a_nl] = torque
    ctrl[a_pos] = cmd_rad - s[S_SLIP]


# ------------------------------------------------------------------ the substeps
@njit(cache=True)
def substeps(fn, m_addr, d_addr, k0, k1, s0, t_s, h, inv_h, n_truth, n_enc,
             ctrl, qfrc, qpos, qvel, qacc, sensordata, xpos, xquat,
             b_act0, b_dof0, q_ref, ff,
             px, pv, tx, tv, drv_p, drv_s,
             g0, a0, raw, raw_t,
             body_ids, truth_t, truth_pos, truth_quat, j,
             v_scratch, reads, enc_buf, q_pan, q_tilt):
    """Physics steps k0 .. k1-1 of a tick (Twin._substeps_python, operation for operation).

    t_s is d.time before step k0 (the kernel advances its copy exactly as mj_step does, time += timestep); returns
    (time after the last step, the truth part's next row, the number of encoder instants written to enc_buf
    as rows (t_s, pan joint angle, tilt joint angle)).
    """
    nb = body_ids.shape[0]
    nv = qvel.shape[0]
    nsd = sensordata.shape[0]
    n_read = 0
    v0, v1 = v_scratch[0], v_scratch[1]
    r0, r1 = reads[0], reads[1]
    for k in range(k0, k1):
        for i in range(6):
            ctrl[b_act0 + i] = q_ref[k, i]
            qfrc[b_dof0 + i] = ff[k, i]
        _actuate(drv_p[0], drv_s[0], px[k], pv[k], ctrl, qpos, qvel)
        _actuate(drv_p[1], drv_s[1], tx[k], tv[k], ctrl, qpos, qvel)
        if k % n_truth == 0:
            _call_md(fn[F_KINEMATICS], m_addr, d_addr)
            truth_t[j] = t_s
            for b in range(nb):
                bid = body_ids[b]
                for c in range(3):
                    truth_pos[j, b, c] = xpos[bid, c]
                for c in range(4):
                    truth_quat[j, b, c] = xquat[bid, c]
            j += 1
        # twin/sensors/specific_force.py: mj_step, then the accelerometer from the step's real acceleration
        for i in range(nv):
            v0[i] = qvel[i]
        _call_md(fn[F_STEP], m_addr, d_addr)
        t_s = t_s + h
        for i in range(nv):
            v1[i] = qvel[i]
            qacc[i] = (v1[i] - v0[i]) * inv_h
            qvel[i] = v0[i]
        _call_md(fn[F_RNEPOST], m_addr, d_addr)
        _call_md(fn[F_SENSORACC], m_addr, d_addr)
        for i in range(nsd):
            r0[i] = sensordata[i]
        for i in range(nv):
            qvel[i] = v1[i]
        _call_md(fn[F_COMVEL], m_addr, d_addr)
        _call_md(fn[F_RNEPOST], m_addr, d_addr)
        _call_md(fn[F_SENSORACC], m_addr, d_addr)
        for i in range(nsd):
            r1[i] = sensordata[i]
            sensordata[i] = 0.5 * r0[i] + 0.5 * r1[i]
        raw_t[k] = t_s - h
        for c in range(3):
            raw[k, c] = sensordata[g0 + c]
            raw[k, 3 + c] = sensordata[a0 + c]
        if (s0 + k + 1) % n_enc == 0:
            enc_buf[n_read, 0] = (s0 + k + 1) * h
            enc_buf[n_read, 1] = qpos[q_pan]
            enc_buf[n_read, 2] = qpos[q_tilt]
            n_read += 1
    return t_s, j, n_read


# ------------------------------------------------------------------ several ticks of an open-loop controller
#: tick_rec's columns: each axis' joint and rotor angle and lost steps at the tick's start, before its first step
R_PAN, R_PAN_ROTOR, R_PAN_LOST, R_TILT, R_TILT_ROTOR, R_TILT_LOST = range(6)


@njit(cache=True)
def ticks(fn, m_addr, d_addr, n_ticks, n_tick, s0, t_s, h, inv_h, n_truth, n_enc,
          ctrl, qfrc, qpos, qvel, qacc, sensordata, xpos, xquat,
          M_addr, M, qfrc_bias, kv, qd, qdd, ff,
          b_act0, b_dof0, q_ref,
          px, pv, tx, tv, drv_p, drv_s,
          g0, a0, raw, raw_t,
          body_ids, truth_t, truth_pos, truth_quat,
          v_scratch, reads, enc_buf, q_pan, q_tilt, q_pan_rotor, q_tilt_rotor, tick_rec):
    """``n_ticks`` whole ticks in one call, for a controller whose commands do not depend on its inputs (the
    drives' plans for all of them are made before): per tick, the state the recorder keeps at its start
    (``tick_rec``), the base feed-forward at that state (mj_fullM into M at M_addr, :func:`base_feedforward`: what
    BaseServoPart.before_tick does), then :func:`substeps`. Rows are the block's steps (tick i: i n_tick ..
    (i + 1) n_tick - 1). Returns (time after the last step, truth rows written, encoder instants written, ticks
    run): the run stops after a tick whose state is no longer finite or whose speed passes 1e4 (Twin._check_stable's
    bounds), for the caller to raise."""
    j = 0
    n_read = 0
    nv = qvel.shape[0]
    nq = qpos.shape[0]
    for i in range(n_ticks):
        k0 = i * n_tick
        tick_rec[i, R_PAN] = qpos[q_pan]
        tick_rec[i, R_PAN_ROTOR] = qpos[q_pan_rotor]
        tick_rec[i, R_PAN_LOST] = drv_s[0, S_LOST]
        tick_rec[i, R_TILT] = qpos[q_tilt]
        tick_rec[i, R_TILT_ROTOR] = qpos[q_tilt_rotor]
        tick_rec[i, R_TILT_LOST] = drv_s[1, S_LOST]
        _call_mdp(fn[F_FULLM], m_addr, d_addr, M_addr)
        base_feedforward(M, b_dof0, qfrc_bias, qd, qdd, kv, ff, k0, k0 + n_tick)
        t_s, j, nr = substeps(fn, m_addr, d_addr, k0, k0 + n_tick, s0, t_s, h, inv_h, n_truth, n_enc,
                              ctrl, qfrc, qpos, qvel, qacc, sensordata, xpos, xquat, b_act0, b_dof0, q_ref, ff,
                              px, pv, tx, tv, drv_p, drv_s, g0, a0, raw, raw_t, body_ids, truth_t, truth_pos,
                              truth_quat, j, v_scratch, reads, enc_buf[n_read:], q_pan, q_tilt)
        n_read += nr
        bad = False
        for c in range(nv):
            if not abs(qvel[c]) <= 1e4:          # NaN too
                bad = True
        qs = 0.0
        for c in range(nq):
            qs += qpos[c]
        if bad or not math.isfinite(qs):
            return t_s, j, n_read, i + 1
    return t_s, j, n_read, n_ticks
