"""The cell-list pair search against brute force."""

import numpy as np
import pytest

from sim.neighbours import build_pairs, spread_pairs


def all_pairs_within(pos, cutoff):
    """Reference: every pair (i < j) closer than ``cutoff``, by brute force."""
    diff = pos[:, None, :] - pos[None, :, :]
    dist = np.sqrt((diff**2).sum(-1))
    i, j = np.nonzero(np.triu(dist < cutoff, k=1))
    return set(zip(i.tolist(), j.tolist()))


@pytest.mark.parametrize("seed", range(4))
def test_cell_list_finds_exactly_the_close_pairs(seed):
    rng = np.random.default_rng(seed)
    n = 300
    pos = np.column_stack([rng.uniform(-0.2, 0.2, (n, 2)), rng.uniform(0, 0.02, n)])
    if seed == 3:
        pos[0] = [5.0, -3.0, 0.0]       # one sphere far away: big cells, still correct
    cutoff = 0.012
    pi = np.zeros(40 * n, dtype=np.int64)
    pj = np.zeros_like(pi)
    count = build_pairs(pos, cutoff, pi, pj)
    found = {(min(a, b), max(a, b)) for a, b in zip(pi[:count], pj[:count])}
    assert len(found) == count
    assert found == all_pairs_within(pos, cutoff)


def test_full_pair_list_is_reported():
    pos = np.zeros((5, 3))
    pos[:, 0] = np.arange(5) * 1e-3
    pi = np.zeros(3, dtype=np.int64)
    assert build_pairs(pos, 0.01, pi, pi.copy()) == -1


def _hexagonal_monolayer(rows, spacing):
    """Centres of a touching hexagonal monolayer (each inner sphere has 6 neighbours)."""
    pts = [((c + 0.5 * (r % 2)) * spacing, r * spacing * np.sqrt(3) / 2, 0.0)
           for r in range(rows) for c in range(rows)]
    return np.array(pts)


def _repeats_within(pi, pj, window):
    """Positions p whose pair shares a sphere with one of the window − 1 pairs before it."""
    bad = []
    for p in range(len(pi)):
        earlier = set(pi[max(p - window + 1, 0):p]) | set(pj[max(p - window + 1, 0):p])
        if pi[p] in earlier or pj[p] in earlier:
            bad.append(p)
    return bad


def test_spread_pairs_is_a_permutation_without_a_shared_sphere_nearby():
    pos = _hexagonal_monolayer(12, 1.0)            # 144 spheres, 3 pairs each
    cutoff = 1.2
    pi = np.zeros(8 * len(pos), dtype=np.int64)
    pj = np.zeros_like(pi)
    count = build_pairs(pos, cutoff, pi, pj)
    before = sorted(zip(pi[:count].tolist(), pj[:count].tolist()))
    assert before == sorted(all_pairs_within(pos, cutoff))
    # what the impulse pass needs: a few consecutive contacts without a shared
    # sphere, so that the processor can overlap them (windows of 3, 6 and 10
    # were measured equally fast; 4 is asked here, not the module's constant)
    window = 4
    # the cell search's order puts a sphere's pairs one after the other
    assert len(_repeats_within(pi[:count], pj[:count], window)) > count // 2
    spread_pairs(pi, pj, count, np.zeros((3, len(pi)), dtype=np.int64),
                 np.zeros(len(pos), dtype=np.int64))
    assert sorted(zip(pi[:count].tolist(), pj[:count].tolist())) == before
    # all but the last few (when few pending pairs are left to choose from)
    bad = _repeats_within(pi[:count], pj[:count], window)
    assert all(p >= count - 2 * window for p in bad), bad
