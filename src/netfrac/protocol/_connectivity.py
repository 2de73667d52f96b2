"""Compiled union-find with periodic image offsets (failure detection)."""

from __future__ import annotations

import numpy as np

from .._numba import kernel


@kernel(inline="always")
def _find(parent, offset, stack, a, acc):
    """Root of ``a``; ``acc`` receives the image offset of ``a`` relative to it.

    ``offset[x]`` is the periodic image of x relative to ``parent[x]``.  Full
    path compression: every node on the path is re-pointed at the root with
    its offset composed along the path.
    """
    d = acc.shape[0]
    depth = 0
    x = a
    while parent[x] != x:
        stack[depth] = x
        depth += 1
        x = parent[x]
    root = x
    # walk back from the node nearest the root: its parent already is the root
    for t in range(depth - 2, -1, -1):
        y = stack[t]
        p = parent[y]
        for k in range(d):
            offset[y, k] += offset[p, k]
        parent[y] = root
    for k in range(d):
        acc[k] = offset[a, k] if a != root else 0
    return root


@kernel
def wraps(n_nodes, bonds, shifts, intact, axis):
    """True if some cluster of intact bonds wraps the periodic ``axis``.

    Union-find over the intact bonds, tracking for every node the periodic
    image it sits in relative to its root.  A bond (i, j, s) inside one
    cluster closes a cycle with winding vector w = o_i + s - o_j; the cluster
    wraps ``axis`` iff some cycle has w[axis] != 0 (the fundamental cycles
    found by the union-find generate all cycles, so none is missed).
    """
    d = shifts.shape[1]
    parent = np.arange(n_nodes)
    offset = np.zeros((n_nodes, d), dtype=np.int64)
    stack = np.empty(n_nodes, dtype=np.int64)
    oi = np.zeros(d, dtype=np.int64)
    oj = np.zeros(d, dtype=np.int64)
    for b in range(bonds.shape[0]):
        if not intact[b]:
            continue
        i = bonds[b, 0]
        j = bonds[b, 1]
        ri = _find(parent, offset, stack, i, oi)
        rj = _find(parent, offset, stack, j, oj)
        if ri != rj:
            parent[rj] = ri
            for k in range(d):
                offset[rj, k] = oi[k] + shifts[b, k] - oj[k]
        elif oi[axis] + shifts[b, axis] - oj[axis] != 0:
            return True
    return False


@kernel
def connected(n_nodes, bonds, intact, group_a, group_b):
    """True if a path of intact bonds joins some node of ``group_a`` to some
    node of ``group_b`` (union-find; images are irrelevant here)."""
    parent = np.arange(n_nodes + 2)
    a_root = n_nodes
    b_root = n_nodes + 1
    for k in range(group_a.shape[0]):
        parent[_find_plain(parent, group_a[k])] = _find_plain(parent, a_root)
    for k in range(group_b.shape[0]):
        parent[_find_plain(parent, group_b[k])] = _find_plain(parent, b_root)
    for b in range(bonds.shape[0]):
        if intact[b]:
            ri = _find_plain(parent, bonds[b, 0])
            rj = _find_plain(parent, bonds[b, 1])
            if ri != rj:
                parent[rj] = ri
    return _find_plain(parent, a_root) == _find_plain(parent, b_root)


@kernel(inline="always")
def _find_plain(parent, x):
    """Root of x with path halving."""
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@kernel
def rejoined(adj_start, adj_node, adj_bond, bonds, shifts, intact, bond, depth, hop, image, queue):
    """True if the ends i, j of ``bond`` (already broken) are still joined
    by a path of at most ``depth`` intact bonds whose image offset from i to
    j equals the broken bond's shift.

    Then the bond's loop has zero winding, so removing the bond changes
    neither the clusters nor any cluster's winding: every cycle through the
    bond can take the path instead with the same winding.  ``hop`` (int32,
    N) must be -1 on entry and is restored; ``image`` (int32, (N, d)) and
    ``queue`` (int32, N) are scratch.
    """
    d = shifts.shape[1]
    i = bonds[bond, 0]
    j = bonds[bond, 1]
    hop[i] = 0
    for k in range(d):
        image[i, k] = 0
    queue[0] = i
    tail = 1
    head = 0
    found = False
    while head < tail and not found:
        u = queue[head]
        head += 1
        h = hop[u]
        if h >= depth:
            continue
        for e in range(adj_start[u], adj_start[u + 1]):
            b = adj_bond[e]
            if not intact[b]:
                continue
            w = adj_node[e]
            sign = 1 if bonds[b, 0] == u else -1
            if w == j:
                same = True
                for k in range(d):
                    if image[u, k] + sign * shifts[b, k] != shifts[bond, k]:
                        same = False
                if same:
                    found = True
                    break
            if hop[w] < 0:
                hop[w] = h + 1
                for k in range(d):
                    image[w, k] = image[u, k] + sign * shifts[b, k]
                queue[tail] = w
                tail += 1
    for k in range(tail):
        hop[queue[k]] = -1
    return found
