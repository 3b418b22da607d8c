"""The deferred bounds of a map change, D (lpastar_update.lpa_scan makes them, lpa_run pushes
them as the queue reaches their keys), a ``Deferred``. A node of D not yet settled is
"pending": dirty (its rhs is stale), though not in the ``dirty`` dict.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


class Deferred(NamedTuple):
    """The deferred bounds, in key order, with a sorted index of their nodes."""

    k1: np.ndarray  # (N,) first keys, ascending
    bound: np.ndarray  # (N,) the lower bounds of min(g, rhs)
    node: np.ndarray  # (N,) int64 their nodes
    by_node: np.ndarray  # (N,) int64 the nodes sorted
    position: np.ndarray  # (N,) int64 each sorted node's index in key order
    settled: np.ndarray  # (N,) bool
    cursor: np.ndarray  # (1,) int64 the next bound to push
    LAYOUT = {"k1": (np.float64, 1), "bound": (np.float64, 1), "node": (np.int64, 1),
              "by_node": (np.int64, 1), "position": (np.int64, 1), "settled": (np.bool_, 1),
              "cursor": (np.int64, 1)}


@njit(cache=True, nogil=True)
def deferred_empty():
    """No deferred bounds."""
    zi = np.zeros(0, np.int64)
    return Deferred(k1=np.zeros(0), bound=np.zeros(0), node=zi, by_node=zi.copy(),
                    position=zi.copy(), settled=np.zeros(0, np.bool_),
                    cursor=np.zeros(1, np.int64))


@njit(cache=True, nogil=True)
def pending(s, D):
    """Index (key order) of ``s`` among the deferred bounds D while it is not settled, else -1:
    a pending node is dirty (its rhs is stale) though it is not in ``dirty``."""
    snodes, spos, done = D.by_node, D.position, D.settled
    n = snodes.shape[0]
    if n == 0:
        return -1
    i = np.searchsorted(snodes, s)
    if i < n and snodes[i] == s and not done[spos[i]]:
        return spos[i]
    return -1


@njit(cache=True, nogil=True)
def is_dirty(s, dirty, D):
    return s in dirty or pending(s, D) >= 0


@njit(cache=True, nogil=True)
def clean(s, dirty, D):
    """``s``'s rhs is being recomputed exactly: it is no longer dirty."""
    if s in dirty:
        del dirty[s]
    j = pending(s, D)
    if j >= 0:
        D.settled[j] = True


@njit(cache=True, nogil=True)
def deferred_next(D):
    """First key of the next deferred bound not yet pushed or settled (inf when none); moves
    the cursor past settled ones."""
    k1, done, cur = D.k1, D.settled, D.cursor
    j = cur[0]
    while j < k1.shape[0] and done[j]:
        j += 1
    cur[0] = j
    return k1[j] if j < k1.shape[0] else np.inf
