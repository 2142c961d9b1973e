"""Paths the thesis uses, as functions t → (P, Ṗ, P̈) in the world [m, m/s, m/s²]; (3,) each for a
scalar t, (*b, 3) for an array t (*b,)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .profiles import sinusoidal, trapezoidal, trapezoidal_duration


def segment_path(start, end, acc, vel):
    """Straight segment with a trapezoidal profile (KSMG's `trapezoidal(time, acc, vel, length)`)."""
    a, b = np.asarray(start, float), np.asarray(end, float)
    length = float(np.linalg.norm(b - a))
    if not length > 1e-12:
        raise ValueError(f"segment_path: start and end coincide ({a})")
    u = (b - a) / length

    def path(t):
        s, sd, sdd = (x[..., None] for x in trapezoidal(t, acc, vel, length))
        return jnp.asarray(a) + s * u, sd * u, sdd * u

    path.duration = trapezoidal_duration(acc, vel, length)
    return path


def polyline_path(points, acc, vel):
    """Through `points` (k ≥ 2, 3) segment by segment, each with its own trapezoidal profile
    (stopping at every corner, as a weld seam or a laser trace A → B → A)."""
    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[0] < 2 or pts.shape[1] != 3:
        raise ValueError(f"polyline_path needs (k ≥ 2, 3) points, got shape {pts.shape}")
    segs = [segment_path(a, b, acc, vel) for a, b in zip(pts[:-1], pts[1:])]
    ends = np.cumsum([sg.duration for sg in segs])
    starts = np.concatenate([[0.0], ends[:-1]])

    def path(t):
        t = jnp.asarray(t)
        P, V, A = segs[0](t - starts[0])
        for sg, t0 in zip(segs[1:], starts[1:]):
            on = (t >= t0)[..., None]
            Pi, Vi, Ai = sg(t - t0)
            P, V, A = jnp.where(on, Pi, P), jnp.where(on, Vi, V), jnp.where(on, Ai, A)
        return P, V, A

    path.duration = float(ends[-1])
    return path


def circle_path(centre, radius, duration, normal=(0.0, 0.0, 1.0), start_angle=0.0):
    """One turn of a circle about `normal` through `centre`, trapezoidal in arc length over `duration`
    (acceleration phases of duration/4 each, as in 4.3.5-C)."""
    c = np.asarray(centre, float)
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    e1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    length = 2 * np.pi * radius
    vel = length / (0.75 * duration)  # cruise for half, accelerate/decelerate a quarter each
    acc = vel / (0.25 * duration)

    def path(t):
        s, sd, sdd = trapezoidal(t, acc, vel, length)
        th = start_angle + s / radius
        r = radius * (jnp.cos(th)[..., None] * e1 + jnp.sin(th)[..., None] * e2)
        dr = radius * (-jnp.sin(th)[..., None] * e1 + jnp.cos(th)[..., None] * e2)
        ddr = -r
        w = sd / radius
        return c + r, dr * w[..., None], dr * (sdd / radius)[..., None] + ddr * (w**2)[..., None]

    path.duration = duration
    return path


def star_path(centre, ray_length=0.24, n_rays=8, ray_time=1.5, plane=("y", "z")):
    """The star of Fig. 4.2 (4.3.5-A): n_rays rays of `ray_length` [m] at equal angles in a world plane,
    each run out and back from the centre with a sinusoidal profile, `ray_time` [s] per ray
    (8 × 1.5 s = 12 s in the thesis). The ray order (A, B, … counter-clockwise from the first axis)
    and the out-and-back split (half the time each way) are our reading of the figure."""
    axes = {"x": 0, "y": 1, "z": 2}
    i, j = axes[plane[0]], axes[plane[1]]
    c = np.asarray(centre, float)
    dirs = np.zeros((n_rays, 3))
    ang = 2 * np.pi * np.arange(n_rays) / n_rays
    dirs[:, i], dirs[:, j] = np.cos(ang), np.sin(ang)
    half = ray_time / 2

    def path(t):
        t = jnp.asarray(t)
        k = jnp.clip(jnp.floor(t / ray_time).astype(int), 0, n_rays - 1)
        tau = jnp.clip(t - k * ray_time, 0.0, ray_time)
        outward = tau < half
        s, sd, sdd = sinusoidal(jnp.where(outward, tau, tau - half), half)
        s = jnp.where(outward, s, 1 - s)
        sd = jnp.where(outward, sd, -sd)
        sdd = jnp.where(outward, sdd, -sdd)
        d = jnp.asarray(dirs)[k]
        done = t > n_rays * ray_time
        s, sd, sdd = (jnp.where(done, 0.0, x)[..., None] for x in (s, sd, sdd))
        return c + ray_length * s * d, ray_length * sd * d, ray_length * sdd * d

    path.duration = n_rays * ray_time
    return path
