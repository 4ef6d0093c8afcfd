"""float64 reference estimators in Python, for the benchmark's numerical error.

They follow the firmware's definitions (firmware/include/plumb/*.h) and are
independent implementations: least squares through numpy's pseudo-inverse
(SVD), the Kalman filter with the explicit Joseph product, NLMS with the
normalised Widrow-Hoff rule. Inputs are the float32-rounded samples the
firmware sees, so the differences are the firmware's numerical error.
"""
from __future__ import annotations

import math

import numpy as np

from .model import from_amplitudes, lsq_coefficients, to_amplitudes, w1_of


def lsq64(x: np.ndarray, k: int, dt: float, w: float, xi: float = 0.0, eq: str = "stable",
          t0: float = 0.0, coef: np.ndarray | None = None):
    """alpha_r, alpha_c, alpha_s per sample (NaN until the window is full)."""
    l = lsq_coefficients(k, dt, w, xi, eq) if coef is None else coef
    n = len(x)
    out = np.full((n, 3), np.nan)
    if n < k:
        return out
    # y[i] = sum_j l[j] x[i-k+1+j]: correlation = convolution with reversed taps
    for r in range(3):
        out[k - 1:, r] = np.convolve(x, l[r][::-1], mode="valid")
    th = w1_of(w, xi, eq) * (t0 + np.arange(n) * dt)
    ac, as_ = to_amplitudes(out[:, 1], out[:, 2], th, eq)
    out[:, 1], out[:, 2] = ac, as_
    return out


def kf64(x: np.ndarray, dt: float, w: float, sigma: float, q: tuple, p0: tuple,
         x0=(0.0, 0.0, 0.0), xi: float = 0.0, eq: str = "stable", form: int = 1):
    """alpha_r per sample of the Kalman filter (form 1 or 2), float64."""
    w1 = float(w1_of(w, xi, eq))
    d = math.exp(-xi * dt)
    st = eq == "stable"
    c = math.cos(w1 * dt) if st else math.cosh(w1 * dt)
    s = math.sin(w1 * dt) if st else math.sinh(w1 * dt)
    sg = -1.0 if st else 1.0
    if form == 1:
        f = (d * c, d * s, sg * d * s, d * c)
    else:
        f = (d * (c + xi / w1 * s), d * s / w1, sg * d * w * w / w1 * s, d * (c - xi / w1 * s))
    phi = np.array([[1, 0, 0], [0, f[0], f[1]], [0, f[2], f[3]]], dtype=float)
    qm = np.diag(q)
    p = np.diag(p0).astype(float)
    xs = np.array(x0, dtype=float)
    h = np.array([1.0, 1.0, 0.0])
    ell = sigma * sigma
    eye = np.eye(3)
    out = np.empty(len(x))
    for i, z in enumerate(x):
        xs = phi @ xs
        p = phi @ p @ phi.T + qm
        ph = p @ h
        sv = h @ ph + ell
        kg = ph / sv
        xs = xs + kg * (z - h @ xs)
        ikh = eye - np.outer(kg, h)
        p = ikh @ p @ ikh.T + ell * np.outer(kg, kg)
        out[i] = xs[0]
    return out


def nlms64(x: np.ndarray, truth: np.ndarray, k: int, dt: float, w: float, sigma: float,
           mu: float, eps: float, updates: int, xi: float = 0.0, eq: str = "stable"):
    """ADALINE alpha_r per sample: LSQ start weights, `updates` NLMS steps on
    the truth targets from the first full window, then frozen (the firmware
    reports how many updates it made before its stopping rule)."""
    wts = lsq_coefficients(k, dt, w, xi, eq).copy()
    n = len(x)
    out = np.full(n, np.nan)
    th = w1_of(w, xi, eq) * np.arange(n) * dt
    tu, tv = from_amplitudes(truth[:, 1], truth[:, 2], th, eq)
    done = 0
    i = k - 1
    while i < n and done < updates:
        a = x[i - k + 1:i + 1]
        y = wts @ a
        out[i] = y[0]
        g = mu / (eps + a @ a)
        e = np.array([truth[i, 0], tu[i], tv[i]]) - y
        wts += g * np.outer(e, a)
        done += 1
        i += 1
    if i < n:
        out[i:] = np.convolve(x, wts[0][::-1], mode="valid")[i - k + 1:]
    return out
