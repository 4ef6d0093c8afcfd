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



EKF_QW_FRAC = 3e-6   # PLUMB_EKF_QW_FRAC (ekf.h)
EKF_ARM_BLOCKS = 4   # blocks after the re-open before the step test arms (ekf_core.c)
EKF_VALID_AFTER = 25  # PLUMB_EKF_VALID_AFTER: valid from B + this many samples after a (re)start
STEP_WINDOWS = (1, 2, 4, 8, 16)  # blocks (periods); PLUMB_EKF_STEP_BLOCKS = 16 kept


def ekf_default_config(w0: float, dt: float, sigma: float) -> dict:
    """plumb_ekf_config_default (firmware/src/ekf_core.c), as a dict."""
    per = 2.0 * math.pi / (w0 * dt)
    return {"x0": (0.0, 0.0, 0.0), "p0": (1e4 * sigma * sigma,) * 3, "p0_w": (0.05 * w0) ** 2,
            "q_r": 0.0, "q_v": 0.0, "q_w": (EKF_QW_FRAC * w0) ** 2, "reopen_frac": 0.1,
            "step_threshold": 5.5, "nis_limit": 10.0, "nis_window": max(1, int(16.0 * per + 0.5)),
            "alpha_v_max": 0.2, "valid_std": sigma}


def ekf_block_len(w0: float, dt: float, equilibrium: str = "stable") -> int:
    """Samples per block of the detector (ekf_core.c block_len): one nominal
    period round(2 pi / (w0 dt)), unstable one e-folding time round(1 / (w0 dt)),
    at least 32."""
    turn = 2.0 * math.pi if equilibrium == "stable" else 1.0
    return max(32, int(turn / (w0 * dt) + 0.5))


def ekf64(x: np.ndarray, dt: float, w0: float, sigma: float, xi: float = 0.0,
          eq: str = "stable", **cfg):
    """The extended Kalman filter of ekf.h in float64, either equilibrium:
    state [alpha_r, u, v, w]; the warm-up (w held for one block), the
    re-open once w has converged, the step detector, the NIS health monitor
    and the range check. Keyword arguments override ekf_default_config
    (q_w in (rad/s)^2 per sample, as in the C config).

    Stable: w1 = sqrt(w^2 - xi^2), the rotation d [[cos, sin], [-sin, cos]]
    of w1 dt, the Jacobian's w column g (v+, -u+), blocks of one period.
    Unstable (eq="unstable"): w1 = sqrt(w^2 + xi^2), the boost
    d [[ch, sh], [sh, ch]], the w column g (v+, u+) (g = dt w / w1), blocks
    of one e-folding time round(1 / (w0 dt)) (ekf_block_len).

    Range (ekf.h "Range"): |u| > alpha_v_max after the update clears valid.
    Stable: the filter runs on. Unstable: it parks on that sample, keeping
    that sample's alpha_r (park_r); from the next sample on it only outputs
    park_r, not valid, until a sample z with |z - park_r| <= alpha_v_max,
    which starts a new run from scratch (x0, P0, warm-up, acquisition, as at
    the start) and is that run's first sample. The twin sees what the
    estimator sees: plumb-hostsim's app rejects ADC codes at the rails before
    the estimator (a fixed-point row's input beyond the converter), so the
    caller feeds it the samples the estimator got (see bench.track_numerics).

    Independent of the firmware's numerics: the transition is built from
    cos/sin (cosh/sinh) of w1 dt directly (no Phi0 R(delta) factoring, no
    Taylor series), the covariance is the plain matrix product F P F^T + Q and the
    Joseph form, alpha_r is one float64 (no compensated pair, no y_ref), the
    window sums are plain sums of the stored blocks (no cumulative sums).
    The decisions and their timing follow ekf.h and firmware/src/ekf_core.c:
    a block's sums are stored the sample after it ends, then one window
    (1, 2, 4, 8, 16 blocks) is tested per sample, then two candidate change
    points per sample, then the restart from the mean since the change
    (the partial block since the block end included).

    Returns a dict: alpha_r, valid (per sample), steps, divergences, w (final),
    step_at (sample indices of the restarts), acquired_at (of the re-opens),
    range_at (unstable: the samples it parked on), reentered_at (the samples
    that started a new run after a park), parked (at the end).
    """
    if eq not in ("stable", "unstable"):
        raise ValueError("eq must be stable or unstable")
    stable = eq == "stable"
    c = {**ekf_default_config(w0, dt, sigma), **cfg}
    L = sigma * sigma
    n = len(x)
    B = ekf_block_len(w0, dt, eq)      # one nominal period (unstable: one e-folding time)
    T = B * dt
    reopen_var = (c["reopen_frac"] * sigma / T) ** 2    # P_ww (u^2 + v^2) T^2 <= (frac sigma)^2
    # unstable: P_ww (u^2 + v^2) has a floor above the 0.1 sigma rule (ekf.h)
    settle_var = reopen_var if stable else (max(c["reopen_frac"], 1.0) * sigma / T) ** 2
    thr2B = c["step_threshold"] ** 2 * B
    nis_a = 1.0 / c["nis_window"]
    H = np.array([1.0, 1.0, 0.0, 0.0])
    eye = np.eye(4)
    d = math.exp(-xi * dt)

    out = np.empty(n)
    valid = np.zeros(n, dtype=bool)
    res = {"steps": 0, "divergences": 0, "step_at": [], "acquired_at": [], "range_at": [],
           "reentered_at": []}
    vmax = c["alpha_v_max"]
    park_r = None                      # unstable, parked: the alpha_r it holds
    st = {}

    def start():
        """x0, P0 with w held (P_ww = 0) for the warm-up of one block."""
        st.update(x=np.array([*c["x0"], w0], dtype=float), P=np.diag([*c["p0"], 0.0]), warm=B,
                  nis=1.0, over=0, acquired=False, since=0, in_block=0, pww_last=0.0,
                  blocks=[], nblocks=0, cur_e=0.0, cur_y=0.0, arm=0,
                  stored=None, test_n=0, best_n=0, best_s2=0.0, loc_k=0)

    def detector_unit():
        """One sample's share of the detector; True when alpha_r restarts."""
        if st["stored"] is not None:                # store the block that ended
            block, st["stored"] = st["stored"], None
            if st["arm"]:                           # still settling: no test, no history
                st["arm"] -= 1
                return False
            st["blocks"] = (st["blocks"] + [block])[-16:]
            st["nblocks"] += 1
            st.update(test_n=1, best_n=0, best_s2=0.0)
            return False
        if st["test_n"]:                            # one window per sample
            m = st["test_n"]
            s = sum(b[0] for b in st["blocks"][-m:])
            if s * s > thr2B * m and (st["best_n"] == 0 or s * s / m > st["best_s2"] / st["best_n"]):
                st["best_s2"], st["best_n"] = s * s, m
            st["test_n"] = 2 * m
            if st["test_n"] > 16 or st["test_n"] > st["nblocks"]:
                st["test_n"] = 0
                if st["best_n"]:
                    st.update(loc_k=1, loc_sa=0.0, loc_sy=0.0, loc_v=-1.0, loc_best=1, loc_y=0.0)
            return False
        if st["loc_k"] == "apply":                  # the restart's second unit: alpha_r
            st["loc_k"] = 0
            return "apply"
        k = st["loc_k"]                             # one candidate change point per sample
        if k <= st["best_n"]:
            st["loc_sa"] += st["blocks"][-k][0]
            st["loc_sy"] += st["blocks"][-k][1]
            if st["loc_v"] < 0.0 or st["loc_sa"] ** 2 / k > st["loc_v"] / st["loc_best"]:
                st["loc_v"], st["loc_best"], st["loc_y"] = st["loc_sa"] ** 2, k, st["loc_sy"]
            st["loc_k"] = k + 1
            return False
        st["loc_k"] = "apply"                       # the first unit: the mean and P
        return "mean"

    start()
    for i in range(n):
        z = float(x[i])
        if park_r is not None:             # parked: hold, until z is back in the interval
            if not abs(z - park_r) <= vmax:
                out[i] = park_r
                continue
            park_r = None                  # a new run from scratch, this sample its first
            start()
            res["reentered_at"].append(i)
        r, u, v, w = st["x"]
        P = st["P"]
        warm = st["warm"] > 0
        if stable:
            w1 = math.sqrt(w * w - xi * xi)
            cs, sn, sg = math.cos(w1 * dt), math.sin(w1 * dt), -1.0
        else:
            w1 = math.sqrt(w * w + xi * xi)
            cs, sn, sg = math.cosh(w1 * dt), math.sinh(w1 * dt), 1.0
        up = d * (cs * u + sn * v)
        vp = d * (sg * sn * u + cs * v)
        g = 0.0 if warm else dt * w / w1      # no w column while w is held
        F = np.array([[1.0, 0.0, 0.0, 0.0],
                      [0.0, d * cs, d * sn, g * vp],
                      [0.0, sg * d * sn, d * cs, sg * g * up],
                      [0.0, 0.0, 0.0, 1.0]])
        P = F @ P @ F.T + np.diag([c["q_r"], c["q_v"], c["q_v"], 0.0 if warm else c["q_w"]])
        ph = P @ H
        S = H @ ph + L
        K = ph / S
        nu = z - (r + up)
        y = z - up                       # what a restart averages
        xs = np.array([r, up, vp, w]) + K * nu
        xs[3] = min(max(xs[3], 0.5 * w0), 1.5 * w0)   # w clamped to +-50 % of w0
        A = eye - np.outer(K, H)
        P = A @ P @ A.T + L * np.outer(K, K)
        st["x"], st["P"] = xs, P

        # health: exponential mean of the NIS (each clipped at 100), judged once acquired
        st["nis"] += nis_a * (min(nu * nu / S, 100.0) - st["nis"])
        if st["nis"] > c["nis_limit"] and st["acquired"]:
            st["over"] += 1
            if st["over"] >= c["nis_window"]:
                res["divergences"] += 1
                start()
                out[i] = st["x"][0]
                continue
        else:
            st["over"] = 0
        st["since"] += 1
        if st["warm"]:
            st["warm"] -= 1
            if st["warm"] == 0:
                P[3, 3] = c["p0_w"]          # now w is free
        if not st["acquired"]:
            settled = False
            if not st["warm"]:
                settled = P[3, 3] * (xs[1] ** 2 + xs[2] ** 2) <= settle_var
                st["in_block"] += 1
                if st["in_block"] >= B:      # or var(w) fell by less than 3 % in a period
                    st["in_block"] = 0       # (unstable: P_ww (u^2 + v^2), ekf_core.c)
                    m = P[3, 3] if stable else P[3, 3] * (xs[1] ** 2 + xs[2] ** 2)
                    if st["pww_last"] > 0.0 and m >= 0.97 * st["pww_last"]:
                        settled = True
                    st["pww_last"] = m
            if settled:                      # forget the leak of the w error, if w moved
                if (xs[3] - w0) ** 2 * (xs[1] ** 2 + xs[2] ** 2) > 9.0 * reopen_var:
                    P[0, 0] = c["p0"][0]
                    P[0, 1:] = P[1:, 0] = 0.0
                st.update(acquired=True, since=0, blocks=[], nblocks=0, in_block=0, cur_e=0.0,
                          cur_y=0.0, arm=EKF_ARM_BLOCKS)
                res["acquired_at"].append(i)
        elif c["step_threshold"] > 0.0:
            st["cur_e"] += nu / math.sqrt(S)
            st["cur_y"] += y
            st["in_block"] += 1
            if st["in_block"] == B:          # handed over, stored by the next sample
                st["stored"] = (st["cur_e"], st["cur_y"])
                st.update(cur_e=0.0, cur_y=0.0, in_block=0)
            elif st["stored"] is not None or st["test_n"] or st["loc_k"]:
                unit = detector_unit()
                if unit == "mean":               # since the change, this partial block too
                    m = st["loc_best"] * B + st["in_block"]
                    st["rs_mean"] = (st["loc_y"] + st["cur_y"]) / m
                    P[0, 0] = L / m
                    P[0, 1:] = P[1:, 0] = 0.0
                    st.update(blocks=[], nblocks=0, in_block=0, cur_e=0.0, cur_y=0.0)
                elif unit == "apply":            # alpha_r with the next sample
                    xs[0] = st["rs_mean"]
                    res["steps"] += 1
                    res["step_at"].append(i)
                    st.update(since=0)
        in_range = abs(xs[1]) <= vmax
        valid[i] = (st["acquired"] and st["since"] >= B + EKF_VALID_AFTER
                    and P[0, 0] <= c["valid_std"] ** 2 and in_range)
        out[i] = xs[0]
        if not in_range and not stable:   # parks: from the next sample on, holds alpha_r
            park_r = float(r)             # as it was before this sample (ekf.h "Range")
            xs[0] = park_r
            out[i] = park_r
            res["range_at"].append(i)
    return {"alpha_r": out, "valid": valid, "w": float(st["x"][3]), "parked": park_r is not None,
            **res}
