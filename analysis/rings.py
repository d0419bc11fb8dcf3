"""The target pattern of P(r, N): rings counted from the wall inward, each with its contrast.

Claim C7 ("rings in P at high N, outer rings first; for N > 57 all rings are
formed", Sec. III A–B). The all-sphere radial density (per-pixel probability
averaged over each ring of the pixel grid, :func:`analysis.radial_profile`)
has a peak for every ring of the packing. We number the rings from the wall
inward (ring 1 touches the wall, at R − r_p), so that ring k means the same
ring at every N, and give each its trough-to-peak ratio:

    ratio_k = max(troughs on either side of peak k) / peak_k,

the trough between two peaks being the smallest density between them (ring 1's
outer side is the wall, where the density falls to 0: only its inner trough
counts; the innermost ring's inner side is the centre region: only its outer
trough counts). A ring is **formed** when ``ratio_k < FORMED_RATIO`` (the
density between it and its neighbours dips below half its peak). A sphere
sitting at the centre of the pattern is a site, not a ring: peaks within one
sphere radius of the centre are left out.

:func:`ring_formation_n` turns a table of per-N ratios into the N at which each
ring forms: the smallest N of the sweep from which on it stays formed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _checks

__all__ = ["FORMED_RATIO", "MAX_RINGS", "RingProfile", "ring_profile", "ring_formation_n"]

#: A ring is formed when the density on both sides dips below this fraction of its peak.
FORMED_RATIO = 0.5
#: Rings numbered from the wall inward: 1 … MAX_RINGS (R/(√3 r_p) ≈ 5.8 for hexagonal rows).
MAX_RINGS = 6
#: A peak lower than this fraction of the highest is noise, not a ring.
MIN_PEAK_FRACTION = 0.2


@dataclass(frozen=True)
class RingProfile:
    """Rings of one radial density, ring 1 at the wall.

    Attributes
    ----------
    radius_m : ndarray, shape (K,)
        Peak radii (m), from the wall inward.
    peak : ndarray, shape (K,)
        Smoothed density at each peak.
    ratio : ndarray, shape (K,)
        Trough-to-peak ratio of each ring (see the module docstring).
    formed : ndarray of bool, shape (K,)
        ``ratio < FORMED_RATIO``.
    centre_peak : bool
        A peak within one sphere radius of the centre was found (and left out).
    """

    radius_m: np.ndarray
    peak: np.ndarray
    ratio: np.ndarray
    formed: np.ndarray
    centre_peak: bool

    @property
    def n_rings(self) -> int:
        return int(self.radius_m.size)

    @property
    def n_formed(self) -> int:
        return int(self.formed.sum())


def _smooth(y, w):
    if w < 1:
        return y
    kern = np.ones(2 * w + 1) / (2 * w + 1)
    pad = np.pad(y, w, mode="edge")
    return np.convolve(pad, kern, mode="valid")


def ring_profile(r_m, density, *, sphere_radius: float, smooth_m: float = 0.5e-3,
                 max_rings: int = MAX_RINGS) -> RingProfile:
    """Rings of a radial density, numbered from the wall inward.

    Parameters
    ----------
    r_m : array_like, shape (K,)
        Ring radii (m), uniform, increasing.
    density : array_like, shape (K,)
        Radial density (any positive scale; NaN counts as 0).
    sphere_radius : float
        r_p (m): peaks closer than r_p to each other are one ring, and peaks
        within r_p of the centre are the centre site, not a ring.
    smooth_m : float
        Half-width (m) of the box smoothing applied first (0: none).
    max_rings : int
        Keep at most this many rings (the outermost).

    Returns
    -------
    RingProfile
    """
    r = np.asarray(r_m, float)
    y = np.nan_to_num(np.asarray(density, float))
    if r.ndim != 1 or r.shape != y.shape or r.size < 5:
        raise ValueError(f"r_m and density must be 1-D of the same length >= 5, got "
                         f"{r.shape} and {y.shape}")
    sphere_radius = _checks.positive(sphere_radius, "sphere_radius")
    if smooth_m < 0:
        raise ValueError(f"smooth_m must be >= 0, got {smooth_m!r}")
    dr = float(r[1] - r[0])
    empty = RingProfile(np.empty(0), np.empty(0), np.empty(0), np.empty(0, bool), False)
    if not np.any(y > 0):
        return empty
    ys = _smooth(y, int(round(smooth_m / dr)))
    top = ys.max()
    cand = [i for i in range(1, ys.size - 1)
            if ys[i] >= ys[i - 1] and ys[i] > ys[i + 1] and ys[i] > MIN_PEAK_FRACTION * top]
    sep = sphere_radius / dr
    peaks: list[int] = []
    for i in sorted(cand, key=lambda k: -ys[k]):
        if all(abs(i - j) >= sep for j in peaks):
            peaks.append(i)
    centre = any(r[i] < sphere_radius for i in peaks)
    peaks = sorted((i for i in peaks if r[i] >= sphere_radius), reverse=True)[:max_rings]
    if not peaks:
        return RingProfile(np.empty(0), np.empty(0), np.empty(0), np.empty(0, bool), centre)
    ratio = []
    for k, i in enumerate(peaks):
        troughs = []
        if k > 0:                      # outer neighbour (towards the wall)
            troughs.append(ys[i:peaks[k - 1] + 1].min())
        if k + 1 < len(peaks):         # inner neighbour
            troughs.append(ys[peaks[k + 1]:i + 1].min())
        ratio.append(max(troughs) / ys[i] if troughs else math.nan)
    ratio = np.array(ratio)
    return RingProfile(r[peaks], ys[peaks], ratio, np.nan_to_num(ratio, nan=1.0) < FORMED_RATIO,
                       centre)


def ring_formation_n(ns, ratios, *, formed_ratio: float = FORMED_RATIO) -> np.ndarray:
    """The N at which each ring forms: the smallest N from which on it stays formed.

    Parameters
    ----------
    ns : array_like, shape (M,)
        The sweep's N.
    ratios : array_like, shape (M, K)
        Trough-to-peak ratio of ring k (from the wall) at each N; NaN where
        the ring was not found (not formed).
    formed_ratio : float

    Returns
    -------
    ndarray, shape (K,)
        N of formation per ring; NaN where the ring is not formed at the
        largest N of the sweep.
    """
    ns = np.asarray(ns, float)
    q = np.asarray(ratios, float)
    if q.ndim != 2 or q.shape[0] != ns.size:
        raise ValueError(f"ratios must have shape ({ns.size}, K), got {q.shape}")
    order = np.argsort(ns)
    ns, q = ns[order], q[order]
    formed = np.nan_to_num(q, nan=1.0) < formed_ratio
    out = np.full(q.shape[1], np.nan)
    for k in range(q.shape[1]):
        if not formed[-1, k]:
            continue
        j = ns.size - 1
        while j > 0 and formed[j - 1, k]:
            j -= 1
        out[k] = ns[j]
    return out
