"""The MPU-6050 model's per-sample arithmetic compiled with numba (the twin's compiled kernel, docs/speed.md).

:class:`twin.sensors.imu._Path` runs, per controller tick, on the ~25 internal samples of the chunk: the random walk
of the offsets, the error model ``(x @ M) * scale + offset``, the white noise, the clip at the ADC's headroom and the
DLPF (scipy's ``lfilter``, direct form II transposed). In numpy that is some 30 small calls per tick, ~150 us. Here
the same operations run in one compiled call, in the same order and with the same roundings:

* the random walk is the sequential sum ``np.cumsum`` computes (carried state first);
* ``x @ M`` stays numpy's (BLAS may fuse multiply-adds; the product is formed before the call);
* the DLPF is scipy's recursion, written as scipy's C code writes it (``y = z0 + b0 x``,
  ``z_n = (z_{n+1} + x b_{n+1}) - y a_{n+1}``, coefficients normalized by a0), on filters zero-padded to one length
  (a zero coefficient adds an exact zero);
* numba emits no fused multiply-add without fastmath, so every product is rounded before its sum, as in numpy.

Bit-identical to the numpy path: tests/unit/twin/test_imu_compiled.py (random chunks, every DLPF setting) and the
whole-run kernel equivalence test (tests/unit/twin/test_kernel_equivalence.py: the Python kernel runs the numpy IMU).
"""
from __future__ import annotations

import numpy as np
from numba import njit


def filter_bank(filters, zi_unit) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(B, A, ZU, C0): the DLPFs as rows zero-padded to one length, normalized by a0 as scipy's lfilter does, their
    unit-step initial states and each one's first column."""
    nf = len(filters)
    L = max([max(len(b), len(a)) for b, a, _ in filters] + [2])
    B, A, ZU = np.zeros((nf, L)), np.zeros((nf, L)), np.zeros((nf, L - 1))
    C0 = np.zeros(nf, dtype=np.int64)
    for i, ((b, a, sl), zu) in enumerate(zip(filters, zi_unit)):
        b, a = np.asarray(b, dtype=float), np.asarray(a, dtype=float)
        B[i, :len(b)], A[i, :len(a)] = b, a
        a0 = A[i, 0]
        B[i] /= a0
        A[i] /= a0
        ZU[i, :zu.shape[0]] = zu[:, 0]
        C0[i] = sl.start
    return B, A, ZU, C0


@njit(cache=True)
def path_run(xm, scale, bias0, z, k, sigma_rw, sigma_w, walk, white, rw, clip, init, B, A, ZU, C0, ZI, u, bias):
    """One chunk of internal samples (``_Path.run`` with a constant temperature), in place.

    xm (m, k) = x @ M; scale, bias0 (k,) the temperature-constant scale and offset; z (m, 2k) the normals (white
    first, walk second), ignored unless ``white``/``walk``; rw (k,) the walk's carried state (updated); ``init``:
    the DLPF states ZI (nf, L-1, 3) start at steady state on the first sample; u (m, k) the output; bias (m, k) the
    total offset per sample (written when ``walk``).
    """
    m = xm.shape[0]
    nf, L = B.shape
    for i in range(m):
        for c in range(k):
            b = bias0[c]
            if walk:
                rw[c] = rw[c] + z[i, k + c] * sigma_rw[c]
                b = b + rw[c]
                bias[i, c] = b
            u[i, c] = xm[i, c] * scale[c] + b
    if init:
        for f in range(nf):
            for c in range(3):
                v = u[0, C0[f] + c]
                v = min(max(v, -clip[C0[f] + c]), clip[C0[f] + c])
                for n in range(L - 1):
                    ZI[f, n, c] = ZU[f, n] * v
    for i in range(m):
        for c in range(k):
            v = u[i, c]
            if white:
                v = v + z[i, c] * sigma_w[c]
            lo = -clip[c]
            v = lo if v < lo else v          # np.maximum(v, -clip): NaN cannot occur (inputs are checked)
            u[i, c] = clip[c] if v > clip[c] else v
    for f in range(nf):
        for c in range(3):
            col = C0[f] + c
            for i in range(m):
                x = u[i, col]
                y = ZI[f, 0, c] + B[f, 0] * x
                for n in range(L - 2):
                    ZI[f, n, c] = ZI[f, n + 1, c] + x * B[f, n + 1] - y * A[f, n + 1]
                ZI[f, L - 2, c] = x * B[f, L - 1] - y * A[f, L - 1]
                u[i, col] = y


@njit(cache=True)
def inputs_ok(t, g, a, limit, dt, tol, t_next, has_next):
    """Mpu6050._check's value tests (shapes checked before): every |x| <= limit (NaN fails), the spacing within
    tol of dt, t[0] continuing the stream. False: the Python check runs and names what failed."""
    n = t.shape[0]
    for k in range(n):
        if not abs(t[k]) <= limit:
            return False
        for c in range(3):
            if not abs(g[k, c]) <= limit or not abs(a[k, c]) <= limit:
                return False
    for k in range(n - 1):
        if abs((t[k + 1] - t[k]) - dt) > tol:
            return False
    if n and has_next and abs(t[0] - t_next) > tol:
        return False
    return True
