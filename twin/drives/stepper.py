"""Stepper drives: the TMC4361A ramp (controllers/models/tmc4361a.py), the command latency, and the stepper's torque.

Per axis, per physics step, the rotor is pulled toward the microstep command theta_cmd by
    T = T_max(|w|) sin(N_r delta) + c_emf (w_cmd - w),   delta = theta_cmd - theta_rotor - slip_offset
(load-angle torque of a two-phase hybrid stepper, eqs 6.1-6.4 reduced to their steady current; the torque-speed
curve T_max falls ~1/w above the corner speed). MuJoCo integrates the linear part kp (ctrl - theta) - c_emf w
implicitly (actuator ``*_stepper``, kp = T_hold N_r); Python adds the remainder (actuator ``*_stepper_nl``), so the
stiff rotor mode stays stable at a 1 ms step. When |N_r delta| passes pi the rotor has slipped to the next
electrical period: slip_offset moves by 2 pi / N_r and 4 full steps are counted as lost (docs/sources.md sec. 4).

Electrical option (StepperParams.electrical, thesis eqs 6.1-6.4): T_max sin(N_r delta) is replaced by the torque of
the two phase currents,
    T = K_m (-i_A sin(N_r theta) + i_B cos(N_r theta))                                   (eq. 6.3)
    L di_A/dt = V_A - R i_A + K_m w sin(N_r theta)                                       (eq. 6.1)
    L di_B/dt = V_B - R i_B - K_m w cos(N_r theta)                                       (eq. 6.2, sign: see below)
driven by a chopper that steers each phase toward its microstep set point i_A* = I cos(N_r theta_cmd),
i_B* = I sin(N_r theta_cmd) with a voltage limited to +-V_supply (PWM averaged: the chopper's ~20-40 kHz is far above
the 1 kHz physics). The thesis prints eq. 6.2 with +K_m w cos; with eq. 6.3's torque that would not conserve energy
(electrical power K_m w (i_A sin + i_B cos) vs shaft power K_m w (-i_A sin + i_B cos)); the sign used here makes the
back-EMF power equal the shaft power (Acarnley's form). With the set point reached, T = K_m I sin(N_r (theta_cmd -
theta)), the steady-current torque, so both models agree below the corner speed.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from twin.plant.params import AxisDriveParams
from controllers.models.tmc4361a import PositionRampGenerator, RampLimits, VelocityRampGenerator


#: AxisDrive's constants as one float row for the compiled kernel (twin/loop/kernel.py), :meth:`AxisDrive.kernel_params`
(P_IDEAL, P_ELECTRICAL, P_TEETH, P_KP, P_THOLD, P_WCORNER, P_CEMF, P_SLIP_PERIOD, P_NSUB, P_R, P_ISET, P_KM, P_VMAX,
 P_DECAY, P_GAIN, P_DT, P_Q, P_V, P_APOS, P_ANL, N_PARAMS) = range(21)
#: AxisDrive's per-step state as one float row, :meth:`AxisDrive.kernel_state` / :meth:`AxisDrive.kernel_load`
S_SLIP, S_LOST, S_IA, S_IB, S_HAS_PREV, S_PREV_CMD, S_PREV_ROT, N_STATE = range(8)


def ramp_limits(p: AxisDriveParams) -> RampLimits:
    """The TMC4361A registers of one axis' drive parameters (axis units)."""
    return RampLimits(vmax_rad_s=p.vmax_rad_s, amax_rad_s2=p.amax_rad_s2, dmax_rad_s2=p.dmax_rad_s2,
                      bow1_rad_s3=p.bow1_rad_s3, bow2_rad_s3=p.bow2_rad_s3, bow3_rad_s3=p.bow3_rad_s3,
                      bow4_rad_s3=p.bow4_rad_s3)


class AxisDrive:
    """Motion controller + stepper of one axis. Ramp state is in axis units; the rotor turns ``ratio`` times."""

    def __init__(self, params: AxisDriveParams, ratio: float, dt_s: float, latency_steps: int):
        self.params, self.ratio, self.dt_s = params, float(ratio), float(dt_s)
        self.latency_steps = int(latency_steps)
        p = params
        # velocity mode: a command is VMAX [axis rad/s]; position mode: XTARGET [axis rad] (AxisDriveParams.mode)
        self.position_mode = p.mode == "position"
        self.ramp = (PositionRampGenerator if self.position_mode else VelocityRampGenerator)(ramp_limits(p))
        st = p.stepper
        self.ideal = st.ideal
        self.teeth = st.rotor_teeth
        self.kp = st.stiffness_nm_rad
        self.t_hold = st.holding_torque_nm
        self.w_corner = st.corner_speed_rad_s
        self.c_emf = st.emf_damping_nms_rad
        self.microstep_rad = st.microstep_rad
        self.slip_period_rad = 2 * math.pi / self.teeth
        self.slip_offset_rad = 0.0
        self.lost_steps = 0          # full steps, counted positive whichever way the rotor slipped
        self._pending: deque[tuple[int, float]] = deque()   # (step index when it reaches the TMC4361A, target)
        self.rotor_offset_rad = 0.0  # rotor angle at axis zero (set by the sim at start)
        self.last_target_rad_s = 0.0
        self.electrical = st.electrical and not st.ideal
        # Electrical state (eqs 6.1-6.2): phase currents [A], and the command / rotor angle of the previous call.
        self.i_a, self.i_b = 0.0, 0.0   # a drive switched on at the first call (the twin settles it before t = 0)
        self._prev_cmd_rad: float | None = None
        self._prev_rotor_rad = 0.0
        n = self._n_sub = st.electrical_substeps
        self._r_ohm, self._i_set, self._km = st.phase_resistance_ohm, st.phase_current_a, st.torque_constant_nm_a
        self._v_max = st.supply_voltage_v
        self._decay = math.exp(-(self.dt_s / n) * st.phase_resistance_ohm / st.phase_inductance_h)  # e^{-h_s R / L}
        self._gain = (1.0 - self._decay) / st.phase_resistance_ohm  # i(h_s) = a i0 + (1 - a) (V - e) / R

    def command(self, step_index: int, target_rad_s: float, latency_steps: int | None = None) -> None:
        """Queue a velocity command sent at physics step ``step_index``; it acts after ``latency_steps`` (default
        the I2C latency from the MCPU; an MCU part writes over SPI with 0). In position mode the value is the
        target axis angle [rad] (XTARGET), not a rate; ``last_target_rad_s`` then holds that angle."""
        if not math.isfinite(target_rad_s):
            kind = "position" if self.position_mode else "velocity"
            raise ValueError(f"{kind} command {target_rad_s!r} for the drive is not finite")
        lat = self.latency_steps if latency_steps is None else int(latency_steps)
        self._pending.append((step_index + lat, float(target_rad_s)))

    def reset_ramp(self) -> None:
        """Fault hook (twin/faults/, drive_reset): the TMC4361A loses its ramp state and registers (XACTUAL,
        VACTUAL, ACTUAL acceleration and VMAX to 0, pending writes lost). The step output stops where it is: the
        rotor command keeps its current microstep position (the lost XACTUAL moves into ``rotor_offset_rad``)."""
        self.rotor_offset_rad += self.ramp.x * self.ratio
        self.ramp = type(self.ramp)(self.ramp.limits)
        self._pending.clear()
        self.last_target_rad_s = 0.0

    def plan(self, step_index: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Rotor position and velocity commands for physics steps step_index .. step_index + n - 1.

        Entry k is the command at the start of step k (time (step_index + k) dt), quantized to microsteps.
        """
        xs, vs, _ = self._sample_plan(step_index, n)
        return self._rotor_x(xs[:n]), vs[:n] * self.ratio

    def plan_ticks(self, step_index: int, n: int,
                   n_ticks: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`plan` for ``n_ticks`` ticks of ``n`` steps in one call, with the commands of all of them already
        queued by :meth:`command` (each sent at its tick's first step, with the default latency). The ramp is
        sampled with the same sequential time sums as tick by tick, so the commands are the same numbers. Also
        returns, per tick, what :meth:`plan` leaves behind for DrivePart.publish: the ramp's rate [rad/s of the
        axis] and ``last_target_rad_s`` after that tick's plan (a command counts there once it was sent by the
        tick and arrived by its end)."""
        N = n * n_ticks
        last, q = self.last_target_rad_s, 0
        xs, vs, taken = self._sample_plan(step_index, N)
        ramp_v = vs[n::n].copy()
        targets = np.empty(n_ticks)
        for b in range(n_ticks):
            end, start = (b + 1) * n, step_index + b * n
            while q < len(taken) and taken[q][0] <= end and taken[q][1] - self.latency_steps <= start:
                last = taken[q][2]
                q += 1
            targets[b] = last
        return self._rotor_x(xs[:N]), vs[:N] * self.ratio, ramp_v, targets

    def _sample_plan(self, step_index: int, n: int) -> tuple[np.ndarray, np.ndarray, list]:
        """The ramp sampled at steps step_index .. step_index + n (n + 1 entries: x [rad], v [rad/s] of the axis,
        entry 0 the current state), taking the queued commands as they arrive; returns the commands taken as
        (step offset, arrival step, target)."""
        xs, vs = np.empty(n + 1), np.empty(n + 1)
        xs[0], vs[0] = self.ramp.x, self.ramp.v
        done = 0
        taken = []
        while done < n:
            nxt = n
            if self._pending and self._pending[0][0] < step_index + n:
                nxt = max(self._pending[0][0] - step_index, done)
            if nxt > done:
                x, v, _ = self.ramp.sample_ahead(self.dt_s, nxt - done)
                xs[done + 1:nxt + 1], vs[done + 1:nxt + 1] = x, v
                done = nxt
            if self._pending and self._pending[0][0] <= step_index + done:
                arrival, target = self._pending.popleft()
                taken.append((done, arrival, target))
                self.last_target_rad_s = target
                if self.position_mode:
                    self.ramp.set_target_position(target)
                else:
                    self.ramp.set_target(target)
        return xs, vs, taken

    def _rotor_x(self, x_axis_rad: np.ndarray) -> np.ndarray:
        q = self.microstep_rad
        return np.round((x_axis_rad * self.ratio + self.rotor_offset_rad) / q) * q

    def bind(self, data, q_rotor: int, v_rotor: int, act_position: int, act_torque: int) -> None:
        """Attach to the MuJoCo data: the rotor joint's qpos/qvel addresses and the two actuators (the implicit
        position servo ``*_stepper`` and the remainder torque ``*_stepper_nl``)."""
        self._ctrl, self._qpos, self._qvel = data.ctrl, data.qpos, data.qvel
        self._q, self._v, self._a_pos, self._a_nl = q_rotor, v_rotor, act_position, act_torque

    def actuate(self, cmd_rad: float, cmd_rate_rad_s: float) -> None:
        """Set the actuators for one physics step toward the rotor command (the one place that drives the rotor).

        Ideal drive: the rotor follows the command exactly. Otherwise: ctrl of ``*_stepper`` is the command less
        the slip offset (MuJoCo's implicit kp part), ``*_stepper_nl`` the remainder (:meth:`nonlinear_torque`).
        """
        ctrl = self._ctrl
        if self.ideal:
            self._qpos[self._q], self._qvel[self._v] = cmd_rad, cmd_rate_rad_s
            ctrl[self._a_pos] = self._qpos[self._q]
            ctrl[self._a_nl] = 0.0
            return
        ctrl[self._a_nl] = self.nonlinear_torque(cmd_rad, cmd_rate_rad_s, self._qpos[self._q], self._qvel[self._v])
        ctrl[self._a_pos] = cmd_rad - self.slip_offset_rad

    def nonlinear_torque(self, cmd_rad: float, cmd_rate_rad_s: float, rotor_rad: float, rotor_rate_rad_s: float) -> float:
        """Remainder torque beyond the implicit linear part; updates slip bookkeeping. Pure float math (hot path)."""
        delta = cmd_rad - rotor_rad - self.slip_offset_rad
        e = self.teeth * delta
        if e > math.pi or e < -math.pi:
            n = round(e / (2 * math.pi))
            self.slip_offset_rad += n * self.slip_period_rad
            self.lost_steps += 4 * abs(n)
            delta -= n * self.slip_period_rad
            e = self.teeth * delta
        if self.electrical:
            return self._electrical_torque(cmd_rad, rotor_rad) - self.kp * delta + self.c_emf * cmd_rate_rad_s
        w = abs(rotor_rate_rad_s)
        t_max = self.t_hold if w <= self.w_corner else self.t_hold * self.w_corner / w
        return t_max * math.sin(e) - self.kp * delta + self.c_emf * cmd_rate_rad_s

    # ------------------------------------------------------------------ the compiled kernel's view (twin/loop/kernel.py)
    def kernel_params(self) -> np.ndarray:
        """The constants the compiled kernel needs, in its P_* order (twin/loop/kernel.py); after :meth:`bind`."""
        p = np.zeros(N_PARAMS)
        p[P_IDEAL], p[P_ELECTRICAL] = float(self.ideal), float(self.electrical)
        p[P_TEETH], p[P_KP], p[P_THOLD], p[P_WCORNER] = self.teeth, self.kp, self.t_hold, self.w_corner
        p[P_CEMF], p[P_SLIP_PERIOD], p[P_NSUB], p[P_R] = self.c_emf, self.slip_period_rad, self._n_sub, self._r_ohm
        p[P_ISET], p[P_KM], p[P_VMAX], p[P_DECAY] = self._i_set, self._km, self._v_max, self._decay
        p[P_GAIN], p[P_DT] = self._gain, self.dt_s
        p[P_Q], p[P_V], p[P_APOS], p[P_ANL] = self._q, self._v, self._a_pos, self._a_nl
        return p

    def kernel_state(self, s: np.ndarray) -> None:
        """Write the per-step state (slip offset, lost steps, phase currents, previous angles) into row ``s``."""
        s[S_SLIP], s[S_LOST], s[S_IA], s[S_IB] = self.slip_offset_rad, self.lost_steps, self.i_a, self.i_b
        has = self._prev_cmd_rad is not None
        s[S_HAS_PREV], s[S_PREV_CMD], s[S_PREV_ROT] = float(has), self._prev_cmd_rad if has else 0.0, \
            self._prev_rotor_rad

    def kernel_load(self, s: np.ndarray) -> None:
        """Take the state back from row ``s`` after the kernel ran (the inverse of :meth:`kernel_state`)."""
        self.slip_offset_rad, self.lost_steps = float(s[S_SLIP]), int(s[S_LOST])
        self.i_a, self.i_b = float(s[S_IA]), float(s[S_IB])
        self._prev_cmd_rad = float(s[S_PREV_CMD]) if s[S_HAS_PREV] else None
        self._prev_rotor_rad = float(s[S_PREV_ROT])

    @property
    def phase_currents_a(self) -> tuple[float, float]:
        """(i_A, i_B) at the latest call (electrical model; 0 before the first call)."""
        return self.i_a, self.i_b

    def _electrical_torque(self, cmd_rad: float, rotor_rad: float) -> float:
        """Advance the phase currents from the previous call to now (eqs 6.1-6.2), return eq. 6.3's torque now.

        Over the physics step the command and the rotor angle move linearly from their previous values to the
        current ones (so w = their difference / dt). Per substep h_s, with the back-EMF frozen at the substep's
        midpoint, the exact solution of L di/dt = V - R i - e is i(h_s) = a i0 + (1 - a)(V - e)/R, a = e^{-h_s R/L};
        the chopper picks the V that lands on the set point at the substep's end, clipped to +-V_supply.
        Pure float math (hot path): the angles advance by rotation recurrences, 6 trig calls per call.
        """
        nr = self.teeth
        prev_cmd, prev_rot = self._prev_cmd_rad, self._prev_rotor_rad
        if prev_cmd is None:
            prev_cmd, prev_rot = cmd_rad, rotor_rad
        self._prev_cmd_rad, self._prev_rotor_rad = cmd_rad, rotor_rad
        n = self._n_sub
        km_w = self._km * (rotor_rad - prev_rot) / self.dt_s
        dc, dr = nr * (cmd_rad - prev_cmd) / n, nr * (rotor_rad - prev_rot) / n
        cdc, sdc, cdr, sdr = math.cos(dc), math.sin(dc), math.cos(dr), math.sin(dr)
        pc, pr = nr * prev_cmd + dc, nr * prev_rot + 0.5 * dr   # set point at the 1st substep's end; rotor at its middle
        cc, sc, cr, sr = math.cos(pc), math.sin(pc), math.cos(pr), math.sin(pr)
        ia, ib, a, k, r, vm, i_set = self.i_a, self.i_b, self._decay, self._gain, self._r_ohm, self._v_max, self._i_set
        for _ in range(n):
            e_a, e_b = -km_w * sr, km_w * cr          # back-EMF of eqs 6.1-6.2 (L di/dt = V - R i - e)
            v = (i_set * cc - a * ia) / k + e_a       # deadbeat voltage for phase A ...
            v = vm if v > vm else (-vm if v < -vm else v)   # ... within the bridge's +-V_supply
            ia = a * ia + k * (v - e_a)
            v = (i_set * sc - a * ib) / k + e_b
            v = vm if v > vm else (-vm if v < -vm else v)
            ib = a * ib + k * (v - e_b)
            cc, sc = cc * cdc - sc * sdc, sc * cdc + cc * sdc
            cr, sr = cr * cdr - sr * sdr, sr * cdr + cr * sdr
        self.i_a, self.i_b = ia, ib
        th = nr * rotor_rad
        return self._km * (-ia * math.sin(th) + ib * math.cos(th))   # eq. 6.3
