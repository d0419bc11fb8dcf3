"""Verlet neighbour list built from a cell list: cost linear in N.

The spheres lie (nearly) in one layer on the bottom, so the cells are
columns over the x–y plane of the current bounding box; z is checked in the
distance test. A pair list with a skin is rebuilt only when some sphere has
moved more than half the skin since the last build, which keeps every pair
that can touch in the meantime.
"""

from __future__ import annotations

import numba as nb
import numpy as np

#: The pair list holds at most this many pairs per sphere (a monolayer of
#: non-overlapping spheres has at most 6 neighbours within 1.2 diameters, a
#: 3D pile 12, each pair counted once).
PAIRS_PER_SPHERE = 8
#: The cell grid holds at most this many cells per sphere (and at least
#: MIN_CELLS), so its work arrays can be allocated once: a sphere flying far
#: away then makes the cells larger, and the list stays correct.
CELLS_PER_SPHERE = 4
MIN_CELLS = 64


def cell_capacity(n: int) -> int:
    """Cells the work arrays of :func:`build_pairs_into` hold for n spheres."""
    return max(CELLS_PER_SPHERE * n, MIN_CELLS)


@nb.njit(cache=True)
def build_pairs_into(pos, cutoff, pair_i, pair_j, cell, order, start):
    """Fill ``pair_i``, ``pair_j`` with every pair closer than ``cutoff``.

    Works in preallocated arrays, so the step loop never allocates.

    Parameters
    ----------
    pos : (N, 3) float array, m
    cutoff : float, m
        Contact distance plus skin.
    pair_i, pair_j : (capacity,) int64 arrays, written in place.
    cell, order : (N,) int64 arrays; start : (cells + 1,) int64 array
        Work space (see :func:`cell_capacity`).

    Returns
    -------
    int
        The number of pairs, or −1 if they do not fit (the caller enlarges).
    """
    n = pos.shape[0]
    if n < 2:
        return 0
    xmin = pos[0, 0]
    xmax = pos[0, 0]
    ymin = pos[0, 1]
    ymax = pos[0, 1]
    for i in range(1, n):
        xmin = min(xmin, pos[i, 0])
        xmax = max(xmax, pos[i, 0])
        ymin = min(ymin, pos[i, 1])
        ymax = max(ymax, pos[i, 1])
    ncx = max(int((xmax - xmin) / cutoff), 1)
    ncy = max(int((ymax - ymin) / cutoff), 1)
    capacity_cells = start.shape[0] - 1
    while ncx * ncy > capacity_cells:
        ncx = max(ncx // 2, 1)
        ncy = max(ncy // 2, 1)
    ncells = ncx * ncy
    # cells at least `cutoff` wide, so neighbours lie in the 3×3 block
    wx = max((xmax - xmin) / ncx, cutoff) * (1.0 + 1e-12)
    wy = max((ymax - ymin) / ncy, cutoff) * (1.0 + 1e-12)
    start[: ncells + 1] = 0
    for i in range(n):
        cx = min(int((pos[i, 0] - xmin) / wx), ncx - 1)
        cy = min(int((pos[i, 1] - ymin) / wy), ncy - 1)
        cell[i] = cx * ncy + cy
        start[cell[i] + 1] += 1
    for c in range(ncells):
        start[c + 1] += start[c]
    # counting sort: place each sphere, advancing its cell's start, then
    # shift the starts back by one cell
    for i in range(n):
        order[start[cell[i]]] = i
        start[cell[i]] += 1
    for c in range(ncells, 0, -1):
        start[c] = start[c - 1]
    start[0] = 0

    cut2 = cutoff * cutoff
    capacity = pair_i.shape[0]
    count = 0
    for i in range(n):
        cx = cell[i] // ncy
        cy = cell[i] % ncy
        for ax in range(max(cx - 1, 0), min(cx + 2, ncx)):
            for ay in range(max(cy - 1, 0), min(cy + 2, ncy)):
                c = ax * ncy + ay
                for k in range(start[c], start[c + 1]):
                    j = order[k]
                    if j <= i:
                        continue
                    dx = pos[i, 0] - pos[j, 0]
                    dy = pos[i, 1] - pos[j, 1]
                    dz = pos[i, 2] - pos[j, 2]
                    if dx * dx + dy * dy + dz * dz < cut2:
                        if count >= capacity:
                            return -1
                        pair_i[count] = i
                        pair_j[count] = j
                        count += 1
    return count


def build_pairs(pos: np.ndarray, cutoff: float, pair_i: np.ndarray, pair_j: np.ndarray) -> int:
    """:func:`build_pairs_into` with its work space allocated here (outside the step loop)."""
    n = len(pos)
    work = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    start = np.zeros(cell_capacity(n) + 1, dtype=np.int64)
    return build_pairs_into(pos, cutoff, pair_i, pair_j, work[0], work[1], start)


#: How many consecutive pairs of the list :func:`spread_pairs` keeps free of
#: a shared sphere, and how many pending pairs it looks at to find one.
SPREAD_WINDOW = 6
SPREAD_SCAN = 24


@nb.njit(cache=True)
def spread_pairs(pair_i, pair_j, count, spare, last_use):
    """Reorder the first ``count`` pairs so that no sphere appears twice in
    any :data:`SPREAD_WINDOW` consecutive pairs, where a greedy pick finds one.

    The impulse pass visits the contacts in the list's order, one after the
    other (Gauss–Seidel), and a contact reads the velocities the previous one
    wrote when they share a sphere: in the order of the cell search (sphere
    i with each of its neighbours j > i in turn) almost every contact waits
    for the one before it. Spread apart, consecutive contacts are independent
    and the processor overlaps them. Any order is a valid Gauss–Seidel pass;
    this one is deterministic (a function of the list alone).

    Parameters
    ----------
    pair_i, pair_j : (capacity,) int64 arrays, reordered in place.
    count : int
    spare : (3, capacity) int64 array; last_use : (N,) int64 array
        Work space.
    """
    window = SPREAD_WINDOW
    for s in range(last_use.shape[0]):
        last_use[s] = -window
    si = spare[0]
    sj = spare[1]
    follow = spare[2]
    for k in range(count):
        si[k] = pair_i[k]
        sj[k] = pair_j[k]
        follow[k] = k + 1
    head = 0
    for p in range(count):
        chosen = head
        before = -1
        prev = -1
        k = head
        for _ in range(SPREAD_SCAN):
            if k >= count:
                break
            if p - last_use[si[k]] >= window and p - last_use[sj[k]] >= window:
                chosen = k
                before = prev
                break
            prev = k
            k = follow[k]
        if before < 0:   # the head, found or (none found) taken anyway
            head = follow[chosen]
        else:
            follow[before] = follow[chosen]
        a = si[chosen]
        b = sj[chosen]
        pair_i[p] = a
        pair_j[p] = b
        last_use[a] = p
        last_use[b] = p
