"""Candidate contact pairs in a deformed periodic cell: a neighbour list with a skin.

The list holds every pair (i, j, k) whose gap ``|x_j + h k - x_i| - r_i - r_j`` is below ``skin``.
It is built with a k-d tree over the nine periodic images of the wrapped centres (so any cell shape
works: the minimum image is found in the deformed cell, not by rounding reduced coordinates), and kept
until the discs or the cell have moved enough that a pair outside it could touch (:func:`needs_rebuild`).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

#: The nine image offsets; index 4 is the cell itself.
OFFSETS = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)], dtype=np.int64)
CENTRE = 4
#: Bits per image component in a contact key (images -2**15 .. 2**15 - 1).
_KBITS = 16


def inv2(a: np.ndarray) -> np.ndarray:
    """Inverse of a (2, 2) matrix in closed form (LAPACK's call costs more than a step of 100 discs)."""
    det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    return np.array([[a[1, 1], -a[0, 1]], [-a[1, 0], a[0, 0]]]) / det


def wrap(x: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres (n, 2) moved into the cell and the integer shifts (n, 2) taken off: x = x_w + h @ shift."""
    s = x @ inv2(h).T
    shift = np.floor(s).astype(np.int64)
    return (s - shift) @ h.T, shift


def build(x: np.ndarray, radius: np.ndarray, h: np.ndarray, skin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs (i, j, k) with i < j and gap below ``skin``, sorted by key; ``x`` must be wrapped.

    Returns i (m,), j (m,), k (m, 2).
    """
    n = len(radius)
    cutoff = 2.0 * float(radius.max()) + skin
    images = (x[None, :, :] + (OFFSETS @ h.T)[:, None, :]).reshape(-1, 2)
    pairs = cKDTree(images).query_pairs(cutoff, output_type="ndarray")
    a, b = pairs[:, 0], pairs[:, 1]
    ia, ib, oa, ob = a % n, b % n, a // n, b // n
    keep = ((oa == CENTRE) | (ob == CENTRE)) & (ia != ib)
    ia, ib, k = ia[keep], ib[keep], OFFSETS[ob[keep]] - OFFSETS[oa[keep]]
    swap = ia > ib
    i = np.where(swap, ib, ia)
    j = np.where(swap, ia, ib)
    k = np.where(swap[:, None], -k, k)
    _, first = np.unique(contact_keys(i, j, k, n), return_index=True)
    i, j, k = i[first], j[first], k[first]
    d = x[j] + k @ h.T - x[i]
    close = np.sqrt(np.einsum("ci,ci->c", d, d)) - radius[i] - radius[j] < skin
    return i[close], j[close], k[close]


def contact_keys(i: np.ndarray, j: np.ndarray, k: np.ndarray, n: int) -> np.ndarray:
    """One int64 per contact, increasing with (i, j, k): matches histories across rebuilds."""
    half = 1 << (_KBITS - 1)
    kk = (k[:, 0] + half) * (1 << _KBITS) + (k[:, 1] + half)
    return (i.astype(np.int64) * n + j) * (1 << (2 * _KBITS)) + kk


def needs_rebuild(
    x: np.ndarray, h: np.ndarray, x_built: np.ndarray, h_built: np.ndarray, skin: float, r_max: float
) -> bool:
    """Whether a pair outside the list may now be closer than touching.

    A gap changes by at most ``2 max|delta| + |A - I| (2 r_max + skin)``, where A = h h_built^-1 is the
    cell's deformation since the build and delta the discs' non-affine displacements.
    """
    A = h @ inv2(h_built)
    delta = x - x_built @ A.T
    move = float(np.sqrt(np.max(np.einsum("ci,ci->c", delta, delta))))
    strain = float(np.sqrt(np.sum((A - np.eye(2)) ** 2)))  # Frobenius: a bound of the spectral norm
    return 2.0 * move + strain * (2.0 * r_max + skin) >= skin
