"""Performance indicators computed from a session log (NumPy, per user). The paper's indicators are
questionnaire scores; these are the measurable quantities behind them:
effort → mean and peak |f_hand|; smoothness → RMS jerk of the robot; stability → oscillation count;
reactivity (Fig. 10) → lag between the interaction force and the setpoint's motion."""

from __future__ import annotations

import numpy as np

VEL_HYSTERESIS = 0.02  # [m/s] a reversal counts when ẋ crosses ∓ this band


def reversals(v, band=VEL_HYSTERESIS) -> int:
    """Sign changes of v with hysteresis ±band."""
    state, n = 0, 0
    for s in np.where(v > band, 1, np.where(v < -band, -1, 0)):
        if s != 0:
            if state != 0 and s != state:
                n += 1
            state = s
    return n


def setpoint_force_lag(f_hl, x_d_hl, dt_hl, max_lag_s=2.0) -> float:
    """[s] lag τ ≥ 0 maximising the correlation of f_h(t) with the setpoint increment x_d(t+τ) - x_d(t+τ-Δ)."""
    dx = np.diff(x_d_hl, prepend=x_d_hl[0])
    f = f_hl - f_hl.mean()
    dx = dx - dx.mean()
    best, arg = -np.inf, 0
    for k in range(int(max_lag_s / dt_hl) + 1):
        c = np.dot(f[: len(f) - k], dx[k:]) / max(len(f) - k, 1)
        if c > best:
            best, arg = c, k
    return arg * dt_hl


def force_by_window(f_hand, dt: float, duration: float, n_windows: int) -> np.ndarray:
    """Mean |f_hand| [N] over each of n_windows equal windows of the active time t < duration
    (one per up-down motion when n_windows = n_motions): the within-session learning curve. (n_windows,)"""
    n = min(int(duration / dt), len(f_hand))
    edges = np.linspace(0, n, n_windows + 1).astype(int)
    f = np.abs(np.asarray(f_hand)[:n])
    return np.array([f[a:b].mean() for a, b in zip(edges[:-1], edges[1:])])


def applied_in_box_fraction(u, box, tol: float = 1e-9) -> dict:
    """Fraction of high-level steps whose applied input u (n, 2) lies in the logged box (n, 4) =
    [lo₁, lo₂, hi₁, hi₂] (Ū of (87)): per input and for both at once."""
    u, box = np.asarray(u).reshape(-1, 2), np.asarray(box).reshape(-1, 4)
    inside = (u >= box[:, :2] - tol) & (u <= box[:, 2:] + tol)
    return {"both": float(inside.all(1).mean()), "per_input": [float(v) for v in inside.mean(0)]}


def session_metrics(log, dt: float, dt_hl: float, duration: float, n_motions: int) -> dict:
    """Indicators over the active window t < duration (one user's log, NumPy arrays)."""
    n = min(int(duration / dt), len(log.ticks.x))
    f = np.asarray(log.ticks.f_hand)[:n]
    a = np.asarray(log.ticks.a)[:n]
    v = np.asarray(log.ticks.v)[:n]
    jerk = np.diff(a) / dt
    n_hl = min(int(duration / dt_hl), len(log.x_d))
    return {
        "mean_abs_force": float(np.mean(np.abs(f))),  # [N]
        "peak_abs_force": float(np.max(np.abs(f))),  # [N]
        "rms_jerk": float(np.sqrt(np.mean(jerk**2))),  # [m/s³]
        "setpoint_force_lag": setpoint_force_lag(np.asarray(log.z[:n_hl, 2]), np.asarray(log.x_d[:n_hl]), dt_hl),  # [s]
        "oscillations": max(reversals(v) - (2 * n_motions - 1), 0),
        "travel": float(np.ptp(np.asarray(log.ticks.x)[:n])),  # [m]
    }
