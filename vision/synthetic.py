"""Random test scenes for the camera: ground truth for detector tests and the benchmark.

Public API
----------
random_scenes(n_frames, n_white=12, seed=0, wall_fraction=0.25,
              contact_fraction=0.3, speed_m_s=0.0) -> (pos_m, vel_m_s)
    Independent frames (not a trajectory): sphere 0 is the tracer, placed
    uniformly in the dish, pressed against the wall in ``wall_fraction`` of
    frames, and touched by a white sphere in ``contact_fraction`` of them;
    white spheres never overlap each other, the tracer or the wall.
cluster_scenes(n_frames, n, seed=0, speed_m_s=0.1) -> (pos_m, vel_m_s)
    A trajectory of the scene the pipeline films: N spheres packed in one
    hexagonal cluster against the wall (the whole dish at N = 78), turning
    rigidly about the dish centre; sphere 0, the farthest from the centre,
    is the tracer (as ``replicate.pipeline.choose_tracer`` picks it).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["random_scenes", "cluster_scenes"]


def random_scenes(n_frames: int, n_white: int = 12, seed: int = 0, wall_fraction: float = 0.25,
                  contact_fraction: float = 0.3, speed_m_s: float = 0.0,
                  dish_radius_m: float = 0.05, sphere_radius_m: float = 0.005):
    """Random sphere configurations; see the module docstring.

    Returns
    -------
    pos_m : (n_frames, 1 + n_white, 2) m, dish frame; sphere 0 the tracer.
    vel_m_s : (n_frames, 1 + n_white, 2) m/s, random directions, |v| = speed_m_s.
    """
    if n_frames < 1 or n_white < 0:
        raise ValueError(f"n_frames = {n_frames}, n_white = {n_white}; allowed: >= 1 and >= 0")
    rng = np.random.default_rng(seed)
    rmax = dish_radius_m - sphere_radius_m
    d2 = (2 * sphere_radius_m) ** 2
    pos = np.full((n_frames, 1 + n_white, 2), np.nan)
    for f in range(n_frames):
        phi = rng.uniform(0, 2 * math.pi)
        rho = rmax if rng.uniform() < wall_fraction else rmax * math.sqrt(rng.uniform())
        pos[f, 0] = rho * math.cos(phi), rho * math.sin(phi)
        placed = [pos[f, 0]]
        if n_white and rng.uniform() < contact_fraction:
            for _ in range(50):
                a = rng.uniform(0, 2 * math.pi)
                p = pos[f, 0] + 2 * sphere_radius_m * np.array([math.cos(a), math.sin(a)])
                if np.hypot(*p) <= rmax:
                    placed.append(p)
                    break
        tries = 0
        while len(placed) < 1 + n_white and tries < 20000:
            tries += 1
            rr = rmax * math.sqrt(rng.uniform())
            a = rng.uniform(0, 2 * math.pi)
            p = np.array([rr * math.cos(a), rr * math.sin(a)])
            if all(((p - q) ** 2).sum() >= d2 for q in placed):
                placed.append(p)
        pos[f, : len(placed)] = placed
    ang = rng.uniform(0, 2 * math.pi, pos.shape[:2])
    vel = speed_m_s * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    return pos, vel


def _hex_sites(spacing: float, r_max: float) -> np.ndarray:
    """Sites (M, 2) of a triangular lattice of ``spacing`` within radius ``r_max``."""
    m = int(math.ceil(r_max / spacing)) + 2
    a, b = np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1), indexing="ij")
    xy = np.stack([spacing * (a + 0.5 * b), spacing * (math.sqrt(3) / 2) * b], axis=-1)
    xy = xy.reshape(-1, 2)
    return xy[np.hypot(xy[:, 0], xy[:, 1]) <= r_max]


def cluster_scenes(n_frames: int, n: int, seed: int = 0, speed_m_s: float = 0.1,
                   frame_interval_s: float = 0.02, dish_radius_m: float = 0.05,
                   sphere_radius_m: float = 0.005):
    """A swirling cluster of ``n`` spheres, the load the pipeline's camera films.

    The n lattice sites (spacing one diameter, or less where n spheres do
    not fit on the lattice inside the dish, N = 78 nearly fills it) nearest
    to a point on the wall side make the cluster; it turns rigidly about the
    dish centre so that its outermost sphere moves at ``speed_m_s`` (the
    tracer's speed in the pipeline's runs is 0.05-0.12 m/s), starting at a
    random angle.

    Returns
    -------
    pos_m : (n_frames, n, 2) m, dish frame; sphere 0 (farthest out) the tracer.
    vel_m_s : (n_frames, n, 2) m/s, the rigid rotation's velocities.
    """
    if n_frames < 1 or n < 1:
        raise ValueError(f"n_frames = {n_frames}, n = {n}; allowed: >= 1 and >= 1")
    if not (math.isfinite(speed_m_s) and speed_m_s >= 0):
        raise ValueError(f"speed_m_s = {speed_m_s!r}; allowed: a finite number >= 0")
    rng = np.random.default_rng(seed)
    r_max = dish_radius_m - sphere_radius_m
    spacing = 2 * sphere_radius_m
    sites = _hex_sites(spacing, r_max)
    while len(sites) < n:  # denser than the lattice: shrink it until n sites fit
        spacing *= 0.99
        sites = _hex_sites(spacing, r_max)
    lean = np.array([r_max, 0.0])
    pick = np.argsort(np.hypot(*(sites - lean).T), kind="stable")[:n]
    body = sites[pick]
    body = body[np.argsort(-np.hypot(body[:, 0], body[:, 1]), kind="stable")]
    rho = np.hypot(body[:, 0], body[:, 1])
    omega = speed_m_s / max(float(rho.max()), 1e-12)
    phi = rng.uniform(0, 2 * math.pi) + omega * frame_interval_s * np.arange(n_frames)
    c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
    pos = np.empty((n_frames, n, 2))
    pos[..., 0] = c * body[:, 0] - s * body[:, 1]
    pos[..., 1] = s * body[:, 0] + c * body[:, 1]
    vel = np.empty_like(pos)
    vel[..., 0] = -omega * pos[..., 1]
    vel[..., 1] = omega * pos[..., 0]
    return pos, vel
