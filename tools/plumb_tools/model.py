"""The sensing element's model: signal synthesis, truth and Cramer-Rao bounds.

Definitions follow ALGORITHMS.md and firmware/include/plumb/osc.h: the
oscillation amplitudes (alpha_c, alpha_s) at time t are the instantaneous
quadrature amplitudes referenced to t = 0,

    u = alpha_v(t),  v = (alpha_v'(t) + xi alpha_v(t)) / w1,
    stable:   alpha_c = u cos(th) - v sin(th),  alpha_s = u sin(th) + v cos(th)
    unstable: alpha_c = u ch(th) - v sh(th),    alpha_s = v ch(th) - u sh(th)

with th = integral of w1 dt (w1 = sqrt(w^2 -/+ xi^2)). For the ideal model
they are constant; with damping they decay as e^{-xi t}.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

TWO_PI = 2.0 * np.pi


@dataclass
class SignalParams:
    rate_hz: float = 1000.0
    duration_s: float = 10.0
    omega_hz: float = 2.0          # the signal's nominal natural frequency
    omega_offset_pct: float = 0.0  # true w = nominal * (1 + pct/100)
    omega_drift_pct_per_s: float = 0.0  # true w drifts linearly
    xi: float = 0.0                # damping rate, 1/s
    equilibrium: str = "stable"    # or "unstable"
    nonlinear: bool = False        # w^2 sin(alpha_v) instead of w^2 alpha_v
    alpha_r: float = 1e-3          # rad
    alpha_r_drift: float = 0.0     # rad/s
    step_at_s: float | None = None
    step_rad: float = 0.0
    amp: float = 1e-3              # oscillation amplitude A at t = 0, rad
    phase_deg: float = 30.0        # phi: alpha_s = A cos(phi), alpha_c = A sin(phi)
    dist_amp: float = 0.0          # additive harmonic disturbance, rad
    dist_hz: float = 0.0
    dist_phase_deg: float = 0.0
    sigma: float = 1e-5            # white sensor noise RMS, rad
    lsb: float = 0.0               # quantisation step, rad (0: none)
    seed: int = 1
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


def w1_of(w, xi, equilibrium):
    return np.sqrt(w * w - xi * xi) if equilibrium == "stable" else np.sqrt(w * w + xi * xi)


def to_amplitudes(u, v, th, equilibrium):
    """Local (u, v) at phase th -> (alpha_c, alpha_s) referenced to t = 0."""
    if equilibrium == "stable":
        c, s = np.cos(th), np.sin(th)
        return u * c - v * s, u * s + v * c
    c, s = np.cosh(th), np.sinh(th)
    return u * c - v * s, v * c - u * s


def from_amplitudes(ac, as_, th, equilibrium):
    """(alpha_c, alpha_s) referenced to t = 0 -> local (u, v) at phase th."""
    if equilibrium == "stable":
        c, s = np.cos(th), np.sin(th)
        return ac * c + as_ * s, as_ * c - ac * s
    c, s = np.cosh(th), np.sinh(th)
    return ac * c + as_ * s, ac * s + as_ * c


def oscillation(p: SignalParams, t: np.ndarray):
    """alpha_v(t) and the truth (alpha_c, alpha_s)(t).

    The truth amplitudes are referenced to the recording's *nominal* model
    (omega_hz and xi: what an estimator is configured with), so that
    alpha_v(t) = alpha_c(t) cos(w1 t) + alpha_s(t) sin(w1 t) holds with the
    nominal w1 at every t. When the true frequency differs (w-offset, drift,
    the amplitude-dependent frequency of the sin ODE) they rotate slowly at
    the difference; alpha_r is unaffected.
    """
    stable = p.equilibrium == "stable"
    if p.equilibrium not in ("stable", "unstable"):
        raise ValueError("equilibrium must be stable or unstable")
    w_nom = TWO_PI * p.omega_hz
    w0 = w_nom * (1.0 + p.omega_offset_pct / 100.0)
    if stable and (p.xi >= w0 or p.xi >= w_nom):
        raise ValueError("xi must be below w for the stable equilibrium")
    phi = np.deg2rad(p.phase_deg)
    ac0, as0 = p.amp * np.sin(phi), p.amp * np.cos(phi)
    drift = p.omega_drift_pct_per_s / 100.0
    w1_0 = w1_of(w0, p.xi, p.equilibrium)

    if not p.nonlinear and drift == 0.0:
        # Closed form of the linear ODE: the state (x, x').
        d = np.exp(-p.xi * t)
        if stable:
            c, s = np.cos(w1_0 * t), np.sin(w1_0 * t)
            x = d * (ac0 * c + as0 * s)
            xd = d * (w1_0 * (as0 * c - ac0 * s)) - p.xi * x
        else:
            c, s = np.cosh(w1_0 * t), np.sinh(w1_0 * t)
            x = d * (ac0 * c + as0 * s)
            xd = d * (w1_0 * (ac0 * s + as0 * c)) - p.xi * x
    else:
        def w_of(tt):
            return w0 * (1.0 + drift * tt)

        sgn = -1.0 if stable else 1.0

        def rhs(tt, y):
            w = w_of(tt)
            f = np.sin(y[0]) if p.nonlinear else y[0]
            return [y[1], -2.0 * p.xi * y[1] + sgn * w * w * f]

        y0 = [ac0, w1_0 * as0 - p.xi * ac0]
        sol = solve_ivp(rhs, (t[0], t[-1]), y0, method="DOP853", t_eval=t,
                        rtol=1e-12, atol=1e-15 * max(p.amp, 1e-12))
        if not sol.success:
            raise RuntimeError(f"ODE integration failed: {sol.message}")
        x, xd = sol.y
    w1n = w1_of(w_nom, p.xi, p.equilibrium)
    ac, as_ = to_amplitudes(x, (xd + p.xi * x) / w1n, w1n * t, p.equilibrium)
    return x, ac, as_


def generate(p: SignalParams):
    """(t, angle, truth (n,3)) for a parameter set; deterministic per seed."""
    n = int(round(p.duration_s * p.rate_hz))
    if n < 2:
        raise ValueError("a recording needs at least 2 samples")
    t = np.arange(n) / p.rate_hz
    alpha_r = np.full(n, p.alpha_r) + p.alpha_r_drift * t
    if p.step_at_s is not None:
        alpha_r = alpha_r + np.where(t >= p.step_at_s, p.step_rad, 0.0)
    alpha_v, ac, as_ = oscillation(p, t)
    rng = np.random.default_rng(p.seed)
    angle = alpha_r + alpha_v
    if p.dist_amp:
        angle = angle + p.dist_amp * np.sin(TWO_PI * p.dist_hz * t + np.deg2rad(p.dist_phase_deg))
    if p.sigma > 0:
        angle = angle + rng.normal(0.0, p.sigma, n)
    if p.lsb > 0:
        angle = np.round(angle / p.lsb) * p.lsb
    return t, angle, np.column_stack([alpha_r, ac, as_])


def effective_sigma(p: SignalParams) -> float:
    """Noise RMS an estimator should be told: white noise plus quantisation."""
    return float(np.sqrt(p.sigma ** 2 + p.lsb ** 2 / 12.0))


def design_matrix(k: int, dt: float, w: float, xi: float = 0.0, equilibrium: str = "stable"):
    """H (k x 3) over window-local times tau_j = (j - (k-1)) dt, j = 0 oldest."""
    tau = (np.arange(k) - (k - 1)) * dt
    w1 = w1_of(w, xi, equilibrium)
    d = np.exp(-xi * tau)
    if equilibrium == "stable":
        return np.column_stack([np.ones(k), d * np.cos(w1 * tau), d * np.sin(w1 * tau)])
    return np.column_stack([np.ones(k), d * np.cosh(w1 * tau), d * np.sinh(w1 * tau)])


def lsq_coefficients(k, dt, w, xi=0.0, equilibrium="stable"):
    """Rows l_r, l_u, l_v (3 x k): the pseudo-inverse of H (SVD, numpy)."""
    return np.linalg.pinv(design_matrix(k, dt, w, xi, equilibrium))


def crb_alpha_r(sigma, k, dt, w, xi=0.0, equilibrium="stable"):
    """Cramer-Rao bound (std) of alpha_r from k samples, w known."""
    h = design_matrix(k, dt, w, xi, equilibrium)
    return float(sigma * np.sqrt(np.linalg.inv(h.T @ h)[0, 0]))


def crb_alpha_r_4p(sigma, k, dt, w, ac, as_, t_end=0.0):
    """Bound (std) of alpha_r with w unknown too (four-parameter model).

    Model alpha(t) = r + ac cos(w t) + as sin(w t) on the window ending at
    t_end; the Fisher information adds the column d alpha/d w. ac, as_ are
    the amplitudes referenced to t = 0.
    """
    t = t_end + (np.arange(k) - (k - 1)) * dt
    c, s = np.cos(w * t), np.sin(w * t)
    dw = t * (-ac * s + as_ * c)
    j = np.column_stack([np.ones(k), c, s, dw])
    return float(sigma * np.sqrt(np.linalg.inv(j.T @ j)[0, 0]))


def crb_alpha_r_4p_span(sigma, t, w, ac, as_, xi=0.0, equilibrium="stable"):
    """Bound (std) of alpha_r with w unknown (four-parameter model) from the
    samples at times t (any span: all samples seen, a window, the samples
    since a step), damping xi known, at the true amplitudes (ac, as_
    referenced to t = 0):

        stable:   alpha(t) = r + e^{-xi t} (ac cos(w1 t) + as sin(w1 t)),  w1 = sqrt(w^2 - xi^2)
        unstable: alpha(t) = r + e^{-xi t} (ac ch(w1 t) + as sh(w1 t)),    w1 = sqrt(w^2 + xi^2)

    Fisher information of (r, ac, as, w); the w column is the model's
    derivative, e^{-xi t} t (w / w1) (-ac sin(w1 t) + as cos(w1 t)) (stable)
    or e^{-xi t} t (w / w1) (ac sh(w1 t) + as ch(w1 t)) (unstable). For
    xi = 0 and a window this is crb_alpha_r_4p. The bound does not depend on
    the amplitude's size (scaling the w column leaves [I^-1]_rr unchanged)
    nor on where t = 0 is put for the same signal (that adds multiples of the
    two oscillation columns to the w column, for ch/sh as for cos/sin); it
    depends on the phase (a little for the stable equilibrium; for the
    unstable one on how the growing and the decaying parts e^{+-w1 t} share
    the amplitude).
    """
    t = np.asarray(t, dtype=float)
    if equilibrium == "stable":
        w1 = float(np.sqrt(w * w - xi * xi))
        d = np.exp(-xi * t)
        c, s = d * np.cos(w1 * t), d * np.sin(w1 * t)
        dw = t * (w / w1) * (-ac * s + as_ * c)
        j = np.column_stack([np.ones_like(t), c, s, dw])
        return float(sigma * np.sqrt(np.linalg.inv(j.T @ j)[0, 0]))
    if equilibrium != "unstable":
        raise ValueError("equilibrium must be stable or unstable")
    w1 = float(np.sqrt(w * w + xi * xi))
    d = np.exp(-xi * t)
    c, s = d * np.cosh(w1 * t), d * np.sinh(w1 * t)
    dw = t * (w / w1) * (ac * s + as_ * c)
    j = np.column_stack([np.ones_like(t), c, s, dw])
    return float(sigma * np.sqrt(_inv_rr(j)))


def _inv_rr(j):
    """[(J^T J)^-1]_00 through the SVD of J with its columns scaled to unit
    norm: the ch, sh columns grow as e^{w t} and are nearly parallel late in
    a span, so J^T J itself would lose the digits that matter."""
    norm = np.linalg.norm(j, axis=0)
    _, sv, vt = np.linalg.svd(j / norm, full_matrices=False)
    return float(np.sum((vt[:, 0] / sv) ** 2) / norm[0] ** 2)
