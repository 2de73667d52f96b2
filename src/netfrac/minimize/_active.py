"""Compiled pieces of the active-region relaxation (private; see
:mod:`netfrac.minimize.active` for the definitions).  No I/O, plain arrays.
"""

from __future__ import annotations

from .._numba import kernel


@kernel
def grow_region(adj_start, adj_node, adj_bond, intact, seeds, depth, in_region, members, n_members, hop, queue):
    """Add to the region every node within ``depth`` hops of a seed node along
    intact bonds (multi-source breadth-first search).

    ``in_region`` (int8, N) flags members and ``members[:n_members]`` lists
    them; both are extended in place.  ``hop`` (int32, N) must be -1 on entry
    and is restored to -1 on exit; ``queue`` (int32, N) is scratch.  Returns
    the new member count.
    """
    tail = 0
    for k in range(seeds.shape[0]):
        s = seeds[k]
        if hop[s] < 0:
            hop[s] = 0
            queue[tail] = s
            tail += 1
    head = 0
    while head < tail:
        u = queue[head]
        head += 1
        if in_region[u] == 0:
            in_region[u] = 1
            members[n_members] = u
            n_members += 1
        h = hop[u]
        if h < depth:
            for e in range(adj_start[u], adj_start[u + 1]):
                w = adj_node[e]
                if hop[w] < 0 and intact[adj_bond[e]]:
                    hop[w] = h + 1
                    queue[tail] = w
                    tail += 1
    for k in range(tail):
        hop[queue[k]] = -1
    return n_members


@kernel
def region_problem(members, n_active, adj_start, adj_node, adj_bond, intact, in_region, local, nodes, bond_ids):
    """The sub-problem of a region: its nodes (the ``n_active`` members
    first, then the halo of outside nodes they are bonded to) and the intact
    bonds with at least one endpoint in the region, each once.

    ``local`` (int32, N) must be -1 on entry; on exit it maps the returned
    nodes to their local index (the caller resets it).  Fills
    ``nodes[:n_nodes]`` and ``bond_ids[:n_bonds]``; returns (n_nodes, n_bonds).
    """
    for k in range(n_active):
        u = members[k]
        local[u] = k
        nodes[k] = u
    n_nodes = n_active
    m = 0
    for k in range(n_active):
        u = members[k]
        for e in range(adj_start[u], adj_start[u + 1]):
            b = adj_bond[e]
            if not intact[b]:
                continue
            w = adj_node[e]
            if in_region[w]:
                if u < w:  # a bond inside the region is met from both ends
                    bond_ids[m] = b
                    m += 1
            else:
                bond_ids[m] = b
                m += 1
                if local[w] < 0:
                    local[w] = n_nodes
                    nodes[n_nodes] = w
                    n_nodes += 1
    return n_nodes, m
