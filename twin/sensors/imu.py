"""Simulated InvenSense MPU-6050 (thesis sec. 3.3, 8.4): error model, DLPF, sample-rate divider, 16-bit registers.

Datasheet: PS-MPU-6000A-00 rev 3.4 (sec. 6.1 gyro, 6.2 accel) and RM-MPU-6000A (registers 25, 26, 116), as
tabulated in docs/sources.md sec. 2. Per axis path (gyro and accel alike), at the internal rate f_i:

    u[m] = diag(1 + s + s_T dT) (I + C) x[m] + b0 + b_T dT + b_rw[m] + w[m]     dT = T(t) - T_ref
    (gyro only: x = omega + k_g f, the linear-acceleration sensitivity k_g times the true specific force f)
    v    = DLPF(u)                       (causal IIR, state kept across calls)
    out  = clip(rint(v / LSB), -32768, 32767)  at every (1 + SMPLRT_DIV)-th gyro sample, then * LSB -> SI

x is the true signal in the sensor frame (X_s up, Y_s right, Z_s forward; specific force for the accelerometer),
s the sensitivity error, C the cross-axis matrix (zero diagonal), b0 the constant offset (ZRO / zero-g), b_rw a
random walk, w white noise of the datasheet density d, drawn per internal sample with sigma = d sqrt(f_i / 2), so
the filtered output has sigma = d sqrt(ENBW) with ENBW = (f_i / 2) sum(h^2) of the DLPF impulse response h.

The parameters, unit errors and register tables are in :mod:`twin.sensors.imu_params`, the DLPF design in
:mod:`twin.sensors.dlpf` and the FIFO in :mod:`twin.sensors.imu_fifo`; all are re-exported here.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import signal

# Re-exports: existing imports of twin.sensors.imu keep working.
from twin.sensors.dlpf import design_dlpf  # noqa: F401
from twin.sensors.imu_fifo import Mpu6050Fifo  # noqa: F401
from twin.sensors.imu_params import (  # noqa: F401
    ACCEL_LSB_PER_G, ACCEL_RATE_HZ, COUNTS_MAX, COUNTS_MIN, DEG, DLPF_TABLE, G0_M_S2, GYRO_LSB_PER_DPS,
    Mpu6050Params, Mpu6050Unit, _HEADROOM, _INPUT_LIMIT, _fail)


#: TEMP_OUT's scale and offset (RM-MPU-6000A sec. 4.18, registers 65-66)
TEMP_LSB_PER_C = 340.0
TEMP_OFFSET_C = 36.53


class ImuBatch(NamedTuple):
    """Output samples completed in one process() call, plus the error parts (ground truth for plots)."""

    t_s: np.ndarray             # (M,) register update times (input timestamps)
    gyro_rad_s: np.ndarray      # (M, 3) register value * LSB
    accel_m_s2: np.ndarray      # (M, 3)
    gyro_counts: np.ndarray     # (M, 3) int16 registers GYRO_XOUT..ZOUT
    accel_counts: np.ndarray    # (M, 3) int16 registers ACCEL_XOUT..ZOUT
    gyro_bias_rad_s: np.ndarray  # (M, 3) total offset at that sample: b0 + b_T dT + b_rw (before the DLPF)
    accel_bias_m_s2: np.ndarray  # (M, 3)
    temperature_c: np.ndarray   # (M,)


class _Sensor(NamedTuple):
    """What one 3-axis sensor contributes to a _Path (SI)."""

    ba: tuple
    lsb: float
    fs_si: float
    cross: tuple
    scale: tuple
    scale_tc: tuple
    bias: tuple
    bias_tc: tuple
    density_si: float
    rw_si: float


class _Path:
    """Sensors sharing one internal rate, as k = 3 * len(sensors) columns: error model, white noise and random
    walk (one draw of 2k normals per internal sample), each sensor's DLPF with state kept across calls."""

    def __init__(self, p: Mpu6050Params, rate_hz: float, sensors: tuple[_Sensor, ...],
                 rng: np.random.Generator) -> None:
        k = self.k = 3 * len(sensors)
        cat = lambda name: np.concatenate([np.asarray(getattr(s, name), dtype=float) for s in sensors])  # noqa: E731
        self.filters = [(s.ba[0], s.ba[1], slice(3 * i, 3 * i + 3)) for i, s in enumerate(sensors)
                        if not (s.ba[0].size == 1 and s.ba[1].size == 1)]
        self.zi_unit = [signal.lfilter_zi(b, a)[:, None] for b, a, _ in self.filters]
        self.zi: list[np.ndarray] | None = None
        self.lsb = np.repeat([s.lsb for s in sensors], 3)
        self.inv_lsb, self.clip_si = 1.0 / self.lsb, _HEADROOM * np.repeat([s.fs_si for s in sensors], 3)
        self.mt = np.zeros((k, k))  # block diagonal: x @ mt = (I + C) x per row and sensor
        for i, s in enumerate(sensors):
            self.mt[3 * i:3 * i + 3, 3 * i:3 * i + 3] = (np.eye(3) + np.asarray(s.cross, dtype=float)).T
        self.s1, self.s_tc, self.b0, self.b_tc = 1.0 + cat("scale"), cat("scale_tc"), cat("bias"), cat("bias_tc")
        self.t0_c, self.ramp, self.tref_c = p.temperature_c, p.temperature_ramp_c_per_s, p.reference_temperature_c
        d_t = self.t0_c - self.tref_c
        self.scale_const, self.bias_const = self.s1 + self.s_tc * d_t, self.b0 + self.b_tc * d_t
        self.sigma_w = np.repeat([s.density_si for s in sensors], 3) * math.sqrt(rate_hz / 2.0)  # density -> sigma
        self.sigma_rw = np.repeat([s.rw_si for s in sensors], 3) / math.sqrt(rate_hz)          # walk step
        self.white, self.walk = bool(self.sigma_w.any()), bool(self.sigma_rw.any())
        self.rng, self.rw = rng, np.zeros((1, k))
        self.compiled = False

    def use_compiled(self) -> None:
        """Run the per-sample arithmetic compiled (twin/sensors/imu_compiled.py, the same bits) when the temperature
        is constant; a temperature ramp keeps the numpy path."""
        if self.ramp != 0.0:
            return
        from twin.sensors import imu_compiled as C
        self._c = C
        self._bank = C.filter_bank(self.filters, self.zi_unit)
        self._ZI = np.zeros((len(self.filters), self._bank[0].shape[1] - 1, 3))
        self._nobias = np.zeros((1, self.k))
        self._noz = np.zeros((1, 2 * self.k))
        self._started = False
        self.compiled = True

    def _run_compiled(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        m, k = x.shape[0], self.k
        z = self.rng.standard_normal((m, 2 * k)) if (self.white or self.walk) else self._noz
        u = np.empty((m, k))
        bias = np.empty((m, k)) if self.walk else self._nobias
        B, A, ZU, C0 = self._bank
        self._c.path_run(x @ self.mt, self.scale_const, self.bias_const, z, k, self.sigma_rw, self.sigma_w, self.walk,
                         self.white, self.rw[0], self.clip_si, not self._started, B, A, ZU, C0, self._ZI, u, bias)
        self._started = True          # the DLPF states in _ZI start from the first sample's steady state once
        return u, (bias if self.walk else self.bias_const), self.t0_c

    def run(self, x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | float]:
        """Filtered signal (m, k), total offset ((m, k) or (k,)) and temperature at each internal sample."""
        if x.shape[0] == 0:
            return np.zeros((0, self.k)), np.zeros((0, self.k)), np.zeros(0)
        if self.compiled:
            return self._run_compiled(x)
        if self.ramp == 0.0:
            temp, scale, bias = self.t0_c, self.scale_const, self.bias_const
        else:
            temp = self.t0_c + self.ramp * t
            d_t = (temp - self.tref_c)[:, None]
            scale, bias = self.s1 + self.s_tc * d_t, self.b0 + self.b_tc * d_t
        if self.white or self.walk:
            z = self.rng.standard_normal((x.shape[0], 2 * self.k))  # per internal sample: k white, k walk steps
            if self.walk:  # cumsum from the carried state keeps the sum order of one long call (bit-identical)
                rw_now = np.cumsum(np.concatenate((self.rw, z[:, self.k:] * self.sigma_rw)), axis=0)[1:]
                self.rw = rw_now[-1:]
                bias = bias + rw_now
        u = (x @ self.mt) * scale + bias
        if self.zi is None:
            u0 = np.minimum(np.maximum(u[0], -self.clip_si), self.clip_si)  # steady state at the first sample
            self.zi = [zu * u0[sl] for zu, (_, _, sl) in zip(self.zi_unit, self.filters)]
        if self.white:
            u += z[:, :self.k] * self.sigma_w
        np.minimum(np.maximum(u, -self.clip_si, out=u), self.clip_si, out=u)
        for i, (b, a, sl) in enumerate(self.filters):
            u[:, sl], self.zi[i] = signal.lfilter(b, a, u[:, sl], axis=0, zi=self.zi[i])
        return u, bias, temp

    def quantize(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Register counts (int16, saturated) and their SI value."""
        counts = np.rint(v * self.inv_lsb)
        np.minimum(np.maximum(counts, COUNTS_MIN, out=counts), COUNTS_MAX, out=counts)
        return counts * self.lsb, counts.astype(np.int16)


def _rows(value: np.ndarray | float, sel: object, m: int, width: int) -> np.ndarray:
    """value[sel], or a constant (scalar, or (width,)) repeated for the m selected rows."""
    arr = np.asarray(value)
    if arr.ndim == (0 if width == 0 else 1):
        return np.full(m, float(arr)) if width == 0 else np.tile(arr, (m, 1))
    return arr[sel]


class Mpu6050:
    """Streaming MPU-6050: feed true sensor-frame signals at input_rate_hz, get the completed register samples.

    ``process(t_s, gyro_true_rad_s, accel_true_m_s2)`` takes (N,) timestamps that continue the previous call's
    (spacing 1/input_rate_hz within 1e-3 of a step) and (N, 3) arrays, and returns (t_out_s, gyro_rad_s,
    accel_m_s2) of every output sample completed in the chunk. Internal samples fall on input indices that are
    multiples of input_rate_hz / internal rate, counted from the first sample ever fed (the first output is
    that sample); the register rate is gyro_rate_hz / (1 + smplrt_div), and the accelerometer value is the
    latest 1 kHz one (datasheet: above 1 kHz it repeats). Any chunking gives bit-identical results: random
    draws are made per internal sample in time order from streams spawned from ``seed``. ``last`` holds the
    full :class:`ImuBatch` of the latest call.
    """

    def __init__(self, params: Mpu6050Params | None = None, seed: int = 0, unit: Mpu6050Unit | None = None,
                 compiled: bool = False) -> None:
        if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
            _fail("Mpu6050", "seed", seed, "an integer >= 0")
        p = self.params = params if params is not None else Mpu6050Params()
        ss_unit, ss_a, ss_b = np.random.SeedSequence(int(seed)).spawn(3)
        self.unit = unit if unit is not None else Mpu6050Unit.draw(p, np.random.default_rng(ss_unit))
        u, mg = self.unit, 1e-3 * G0_M_S2
        gyro = _Sensor(p.gyro_dlpf_ba, p.gyro_lsb_rad_s, p.gyro_fs_dps * DEG, u.gyro_cross_axis, u.gyro_scale_error,
                       u.gyro_scale_tempco_per_c, u.gyro_bias_rad_s, u.gyro_bias_tempco_rad_s_per_c,
                       p.gyro_noise_density_dps_rthz * DEG, p.gyro_bias_rw_dps_rts * DEG)
        accel = _Sensor(p.accel_dlpf_ba, p.accel_lsb_m_s2, p.accel_fs_g * G0_M_S2, u.accel_cross_axis,
                        u.accel_scale_error, u.accel_scale_tempco_per_c, u.accel_bias_m_s2,
                        u.accel_bias_tempco_m_s2_per_c, p.accel_noise_density_ug_rthz * 1e-3 * mg,
                        p.accel_bias_rw_mg_rts * mg)
        self._kg = round(p.input_rate_hz / p.gyro_rate_hz)   # input samples per gyro internal sample
        self._ka = round(p.input_rate_hz / ACCEL_RATE_HZ)    # ... per accel internal sample
        if self._kg == self._ka:  # CFG 1..6: one 6-column path on the 1 kHz grid (half the numpy calls)
            self._both = _Path(p, ACCEL_RATE_HZ, (gyro, accel), np.random.default_rng(ss_a))
        else:                     # CFG 0: gyro at 8 kHz, accel at 1 kHz
            self._gyro = _Path(p, p.gyro_rate_hz, (gyro,), np.random.default_rng(ss_a))
            self._accel = _Path(p, ACCEL_RATE_HZ, (accel,), np.random.default_rng(ss_b))
            self._accel_last: tuple | None = None  # (v, bias, temp) of the latest accel sample, rows of 1
        self._compiled_check = None
        if compiled:                                        # twin/sensors/imu_compiled.py: the same numbers
            for path in ((self._both,) if self._kg == self._ka else (self._gyro, self._accel)):
                path.use_compiled()
            from twin.sensors.imu_compiled import inputs_ok
            self._compiled_check = inputs_ok
        self._div = 1 + p.smplrt_div
        self._g_sens = p.gyro_g_sensitivity_rad_s_per_m_s2
        self._dt_s = 1.0 / p.input_rate_hz
        self._n_in = 0
        self._t_next: float | None = None
        self._t_last = 0.0
        e3, e = np.zeros((0, 3)), np.zeros(0)
        self._empty = ImuBatch(e, e3, e3, e3.astype(np.int16), e3.astype(np.int16), e3, e3, e)
        self.last: ImuBatch = self._empty

    def _check(self, t: np.ndarray, g: np.ndarray, a: np.ndarray) -> None:
        n = t.shape[0] if t.ndim == 1 else -1
        tol = 1e-3 * self._dt_s
        if (self._compiled_check is not None and n >= 0 and g.shape == (n, 3) and a.shape == (n, 3)
                and self._compiled_check(t, g, a, _INPUT_LIMIT, self._dt_s, tol,
                                         0.0 if self._t_next is None else self._t_next, self._t_next is not None)):
            return                           # the value tests below, compiled; when one fails, they name it
        for name, arr in (("t_s", t), ("gyro_true_rad_s", g), ("accel_true_m_s2", a)):
            want = (n,) if name == "t_s" else (n, 3)
            if arr.shape != want or n < 0:
                raise ValueError(f"Mpu6050.process: {name} has shape {arr.shape}; "
                                 f"expected {want if n >= 0 else '(N,)'}")
            if n and not np.abs(arr).max() <= _INPUT_LIMIT:  # also False for NaN
                raise ValueError(f"Mpu6050.process: {name} contains NaN, inf or |x| > {_INPUT_LIMIT:g} "
                                 "(an unstable simulation?)")
        if n > 1 and np.abs((t[1:] - t[:-1]) - self._dt_s).max() > tol:
            raise ValueError(f"Mpu6050.process: t_s spacing must be 1/input_rate_hz = {self._dt_s} s")
        if n and self._t_next is not None and abs(t[0] - self._t_next) > tol:
            raise ValueError(f"Mpu6050.process: t_s[0] = {t[0]!r} does not continue the stream; "
                             f"expected {self._t_next!r}")

    def process(self, t_s, gyro_true_rad_s, accel_true_m_s2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Feed N true samples; return (t_out_s (M,), gyro_rad_s (M, 3), accel_m_s2 (M, 3))."""
        b = self.process_batch(t_s, gyro_true_rad_s, accel_true_m_s2)
        return b.t_s, b.gyro_rad_s, b.accel_m_s2

    def process_batch(self, t_s, gyro_true_rad_s, accel_true_m_s2) -> ImuBatch:
        """Like :meth:`process`, returning the :class:`ImuBatch` (registers and error parts too)."""
        t = np.asarray(t_s, dtype=float)
        g = np.asarray(gyro_true_rad_s, dtype=float)
        a = np.asarray(accel_true_m_s2, dtype=float)
        self._check(t, g, a)
        if self._g_sens != 0.0:  # linear-acceleration sensitivity (datasheet sec. 6.1), from the true specific force
            g = g + self._g_sens * a
        n, n0, kg = t.shape[0], self._n_in, self._kg
        if n == 0:
            self.last = self._empty
            return self.last
        self._n_in, self._t_last = n0 + n, float(t[-1])
        self._t_next = self._t_last + self._dt_s
        off = (-n0) % kg                              # first internal sample of this chunk
        off_o = (-n0) % (kg * self._div)              # first output sample of this chunk
        sel = slice((off_o - off) // kg, None, self._div)
        if kg == self._ka:
            tk = t[off::kg]
            v, bias, temp = self._both.run(np.concatenate((g[off::kg], a[off::kg]), axis=1), tk)
            t_out = tk[sel].copy()  # never a view of the caller's buffer
            m = t_out.shape[0]
            si, counts = self._both.quantize(v[sel])
            bias = _rows(bias, sel, m, 6)
            self.last = ImuBatch(t_out, si[:, :3], si[:, 3:], counts[:, :3], counts[:, 3:], bias[:, :3],
                                 bias[:, 3:], _rows(temp, sel, m, 0))
            return self.last
        return self._process_multirate(t, g, a, n, n0, off, off_o, sel)

    def _process_multirate(self, t, g, a, n, n0, off, off_o, sel) -> ImuBatch:
        """CFG 0: gyro at 8 kHz; each output takes the latest 1 kHz accelerometer sample."""
        kg, ka = self._kg, self._ka
        tg = t[off::kg]
        vg, bg, temp = self._gyro.run(g[off::kg], tg)
        t_out = tg[sel].copy()
        m = t_out.shape[0]
        off_a = (-n0) % ka
        ext = [self._accel_last] if self._accel_last is not None else []
        if off_a < n:
            va, ba, ta = self._accel.run(a[off_a::ka], t[off_a::ka])
            ext.append((va, _rows(ba, slice(None), va.shape[0], 3), _rows(ta, slice(None), va.shape[0], 0)))
            self._accel_last = tuple(x[-1:] for x in ext[-1])
        q0 = (n0 + off_a) // ka - (len(ext) - (off_a < n))      # global accel index of the first row of ext
        asel = (n0 + np.arange(off_o, n, kg * self._div)) // ka - q0
        va, ba = (np.concatenate([e[i] for e in ext]) for i in range(2))
        gyro_si, gyro_counts = self._gyro.quantize(vg[sel])
        accel_si, accel_counts = self._accel.quantize(va[asel])
        self.last = ImuBatch(t_out, gyro_si, accel_si, gyro_counts, accel_counts, _rows(bg, sel, m, 3),
                             ba[asel], _rows(temp, sel, m, 0))
        return self.last

    def _paths(self) -> tuple[tuple[_Path, slice], tuple[_Path, slice]]:
        if self._kg == self._ka:
            return (self._both, slice(0, 3)), (self._both, slice(3, 6))
        return (self._gyro, slice(0, 3)), (self._accel, slice(0, 3))

    def _bias_now(self, which: int) -> np.ndarray:
        path, sl = self._paths()[which]
        d_t = self.temperature_c - path.tref_c
        return (path.b0 + path.b_tc * d_t + path.rw[0])[sl]

    @property
    def gyro_bias_rad_s(self) -> np.ndarray:
        """Current total gyro offset (b0 + b_T dT + random walk) at the latest internal sample."""
        return self._bias_now(0)

    @property
    def accel_bias_m_s2(self) -> np.ndarray:
        """Current total accelerometer offset at the latest internal sample."""
        return self._bias_now(1)

    @property
    def temp_out_c(self) -> float:
        """The die temperature as the MCPU reads it: TEMP_OUT (registers 65-66, int16) = (T - 36.53) * 340
        (RM-MPU-6000A sec. 4.18: Temperature in C = TEMP_OUT / 340 + 36.53), rounded and saturated."""
        counts = min(max(round((self.temperature_c - TEMP_OFFSET_C) * TEMP_LSB_PER_C), COUNTS_MIN), COUNTS_MAX)
        return counts / TEMP_LSB_PER_C + TEMP_OFFSET_C

    @property
    def temperature_c(self) -> float:
        """Die temperature at the latest input sample (t = 0 before any)."""
        return self.params.temperature_c + self.params.temperature_ramp_c_per_s * self._t_last
