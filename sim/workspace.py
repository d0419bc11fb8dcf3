"""The work buffers of one simulation, allocated once: the step loop never allocates.

A :class:`Workspace` is a NamedTuple of arrays, which numba passes to a kernel
as one argument; every kernel reads and writes the fields it needs by name.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sim.contacts import seed_state
from sim.neighbours import PAIRS_PER_SPHERE, cell_capacity

# Slots of the diagnostics array the force kernel writes.
D_MAX_OVERLAP = 0     # largest overlap this evaluation (m)
D_MAX_OVERLAP_SPHERE = 1
D_CONTACTS = 2        # number of contacts (pairs + boundaries)
N_DIAG = 3


class Workspace(NamedTuple):
    """Buffers of a simulation of N spheres (shapes; all written in place).

    Attributes
    ----------
    force, torque : (N, 3) float
        The last force evaluation (N, N m), friction impulses not included.
    vel : (N, 3) float
        The velocities as the force kernel sees them (Gear6 keeps dt · v).
    diag : (N_DIAG,) float
        Largest overlap (m), its sphere, number of contacts.
    status : (3,) int64
        (code, step, sphere) of the first instability (:mod:`sim.integrators`).
    rng : (1,) uint64
        The bottom roughness generator (:func:`sim.contacts.rng_uniform`).
    pair_i, pair_j : (P,) int64; n_pairs : (1,) int64
        The neighbour list (:mod:`sim.neighbours`).
    pair_spare : (3, P) int64; last_use : (N,) int64
        :func:`sim.neighbours.spread_pairs`'s work space.
    ref : (N, 3) float
        Positions at the last neighbour-list build (m).
    cell, order : (N,) int64; start : (cells + 1,) int64
        The cell list's work space.
    contact_ij : (P, 2) int64; contact_nf : (P, 4) float
        The sphere–sphere contacts of the last force evaluation, for the
        impulse pass: (i, j) and (n_x, n_y, n_z, F_n), n from j to i.
    bottom_i, wall_i : (N,) int64; bottom_nf : (4, N) float; wall_nf : (N, 4) float
        The same for the sphere–bottom and sphere–wall contacts (the bottom's
        by rows, so that the impulse pass's loop over them vectorises).
    bottom_uw : (6, N) float
        The impulse pass's copy of the velocities and spins of the spheres
        on the bottom, by rows (see :func:`sim.impulses.make_impulse_pass`).
    n_recorded : (3,) int64
        How many contacts of each kind were recorded (pairs, bottom, wall).
    """

    force: np.ndarray
    torque: np.ndarray
    vel: np.ndarray
    diag: np.ndarray
    status: np.ndarray
    rng: np.ndarray
    pair_i: np.ndarray
    pair_j: np.ndarray
    n_pairs: np.ndarray
    pair_spare: np.ndarray
    last_use: np.ndarray
    ref: np.ndarray
    cell: np.ndarray
    order: np.ndarray
    start: np.ndarray
    contact_ij: np.ndarray
    contact_nf: np.ndarray
    bottom_i: np.ndarray
    bottom_nf: np.ndarray
    bottom_uw: np.ndarray
    wall_i: np.ndarray
    wall_nf: np.ndarray
    n_recorded: np.ndarray


def make_workspace(n: int, seed: int) -> Workspace:
    """Zeroed buffers for n spheres, the roughness generator seeded from ``seed``."""
    pairs = PAIRS_PER_SPHERE * n + 16
    return Workspace(
        force=np.zeros((n, 3)),
        torque=np.zeros((n, 3)),
        vel=np.zeros((n, 3)),
        diag=np.zeros(N_DIAG),
        status=np.zeros(3, dtype=np.int64),
        rng=seed_state(seed),
        pair_i=np.zeros(pairs, dtype=np.int64),
        pair_j=np.zeros(pairs, dtype=np.int64),
        n_pairs=np.zeros(1, dtype=np.int64),
        pair_spare=np.zeros((3, pairs), dtype=np.int64),
        last_use=np.zeros(n, dtype=np.int64),
        ref=np.zeros((n, 3)),
        cell=np.zeros(n, dtype=np.int64),
        order=np.zeros(n, dtype=np.int64),
        start=np.zeros(cell_capacity(n) + 1, dtype=np.int64),
        contact_ij=np.zeros((pairs, 2), dtype=np.int64),
        contact_nf=np.zeros((pairs, 4)),
        bottom_i=np.zeros(n, dtype=np.int64),
        bottom_nf=np.zeros((4, n)),
        bottom_uw=np.zeros((6, n)),
        wall_i=np.zeros(n, dtype=np.int64),
        wall_nf=np.zeros((n, 4)),
        n_recorded=np.zeros(3, dtype=np.int64),
    )
