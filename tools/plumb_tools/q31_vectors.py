"""Shared test vectors of the fixed-point least squares: ADC code sequences
(with INT32_MIN/MAX, zero, full-scale and saturating runs) and the float64
estimates numpy gives for them, checked by tests/unit/test_lsq.c against
lsq-q31 and by tools/tests/test_vectors.py against numpy.

    python -m plumb_tools.q31_vectors tests/vectors/q31_cases.txt

Format: '#' comment lines; per case a line
    case K DT_S OMEGA_RAD_S XI EQUILIBRIUM(0 stable, 1 unstable) N
then N lines 'N CODE ALPHA_R ALPHA_C ALPHA_S SAT': the input code as given
(any int32; the estimator saturates it to 24 bits), and from sample K-1 on
the float64 estimate in LSB (the window of saturated codes times numpy's
pseudo-inverse, referenced to t = 0 with t_n = n DT, osc.h), '-' before.
SAT is a bit mask: 1 the input clips (the estimate is still that of the
clipped codes), 2 an estimate, or the local (u, v) it is rotated from, lies
beyond the Q.8 range (|x| >= 2^23 LSB: the firmware must flag it and clamp;
the other outputs of that sample are then unspecified).
"""
from __future__ import annotations

import sys

import numpy as np

from .model import design_matrix
from .vectors import write_vector_file

FS = 2**23
I32 = 2**31 - 1
CASES = [  # (K, dt, w, xi, eq, codes)
    (64, 1e-3, 2 * np.pi * 20.0, 0.0, "stable",
     lambda rng: np.concatenate([np.zeros(70), np.full(70, I32), np.full(70, -I32 - 1),
                                 np.floor(0.9 * FS * np.sin(2 * np.pi * 20.0 * 1e-3 * np.arange(90)) + 0.5)])),
    (37, 1e-3, 2 * np.pi * 13.0, 0.0, "stable",
     lambda rng: rng.integers(-FS, FS, 150).astype(float)),          # saturating estimates
    (50, 1e-3, 2 * np.pi * 4.0, 0.0, "unstable",
     lambda rng: rng.integers(-10**6, 10**6, 120).astype(float)),
    (40, 2e-3, 2 * np.pi * 5.0, 1.5, "stable",
     lambda rng: np.concatenate([np.full(60, FS - 1), np.full(60, -FS)])),
]


def expected(k, dt, w, xi, eq, codes):
    h = design_matrix(k, dt, w, xi, eq)
    pinv = np.linalg.pinv(h)
    x = np.clip(codes, -FS, FS - 1)
    w1 = np.sqrt(w * w - xi * xi) if eq == "stable" else np.sqrt(w * w + xi * xi)
    rows = []
    for n in range(len(codes)):
        clipped = int(x[n] != codes[n])
        if n < k - 1:
            rows.append(None)
            continue
        r, u, v = pinv @ x[n - k + 1:n + 1]
        th = w1 * n * dt
        if eq == "stable":
            c, s = u * np.cos(th) - v * np.sin(th), u * np.sin(th) + v * np.cos(th)
        else:
            c, s = u * np.cosh(th) - v * np.sinh(th), v * np.cosh(th) - u * np.sinh(th)
        sat = clipped | (2 if any(abs(e) >= FS for e in (r, u, v, c, s)) else 0)
        rows.append((r, c, s, sat))
    return rows


def _lines():
    rng = np.random.default_rng(2026)
    out = ["# lsq-q31 shared vectors (numpy float64). Regenerate with:",
           "#   python -m plumb_tools.q31_vectors tests/vectors/q31_cases.txt"]
    for k, dt, w, xi, eq, gen in CASES:
        codes = gen(rng)
        out.append(f"case {k} {dt!r} {w!r} {xi!r} {0 if eq == 'stable' else 1} {len(codes)}")
        for n, (c, e) in enumerate(zip(codes, expected(k, dt, w, xi, eq, codes))):
            if e is None:
                out.append(f"{n} {int(c)} - - - -")
            else:
                out.append(f"{n} {int(c)} {e[0]:.6f} {e[1]:.6f} {e[2]:.6f} {e[3]}")
    return out


def main(argv=None):
    return write_vector_file(argv, __doc__, _lines)


if __name__ == "__main__":
    sys.exit(main())
