"""Root module search, Algorithm 1 (Sec. 4.1, Eq. 1).

The root tau of a tree topology is its centre (McColm 2004): the module with
``CN^tau(c) <= |V|/2`` for every face c, where ``CN^v(c)`` counts the modules
reached from v through its face c.  As in Algorithm 1 we root the tree at an
arbitrary module v0 (the first one listed), accumulate subtree sizes bottom-up
(height 1, 2, ... H), and read off CN for every face in O(|V|):

* for a face c of v joining a child u:  ``CN^v(c) = |subtree(u)|``;
* for the face of v joining its parent:  ``CN^v(c) = |V| - |subtree(v)|``
  (Algorithm 1, line 8);
* unused faces count 0.

CN is invariant under the choice of v0.  A tree has one centre or two adjacent
ones (when an edge splits V into halves); between two we take the one giving
the shallower rooted tree (fewer sequential groups in Algorithm 2), then the
smaller id, so the choice is deterministic.

References
----------
Liu, C. and Yim, M. (2017). Configuration recognition with distributed
information for modular robots. ISRR.
"""

from __future__ import annotations

from collections import deque

from .geometry import Face
from .model import RootedTree, Topology, id_key

__all__ = ["adjacency", "connector_counts", "find_root", "rooted_tree"]


def adjacency(topology: Topology) -> dict:
    """``v -> [(face of v, neighbour, neighbour's face), ...]`` in connection-file order."""
    adj = {v: [] for v in topology.modules}
    for c in topology.connections:
        adj[c.a].append((c.face_a, c.b, c.face_b))
        adj[c.b].append((c.face_b, c.a, c.face_a))
    return adj


def rooted_tree(topology: Topology, root, adj: dict | None = None) -> RootedTree:
    """Root the tree topology at ``root`` by breadth-first search.

    Parameters
    ----------
    topology : Topology
        Must be a tree (see :mod:`smores_cli.core.validation`).
    root : ModuleId

    Returns
    -------
    RootedTree
        Parents, mating faces and depths d(v) (Sec. 5.2).
    """
    adj = adjacency(topology) if adj is None else adj
    parent, face, parent_face, depth = {root: None}, {root: None}, {root: None}, {root: 0}
    order = [root]
    queue = deque([root])
    while queue:
        v = queue.popleft()
        for f, u, fu in adj[v]:
            if u in parent:
                continue
            parent[u], face[u], parent_face[u], depth[u] = v, fu, f, depth[v] + 1
            order.append(u)
            queue.append(u)
    return RootedTree(root=root, order=tuple(order), parent=parent, face=face,
                      parent_face=parent_face, depth=depth)


def connector_counts(topology: Topology, adj: dict | None = None) -> dict:
    """CN^v(c) for every module v and face c (Eq. 1), by Algorithm 1.

    Returns
    -------
    dict
        ``v -> {Face: int}`` with all four faces.
    """
    adj = adjacency(topology) if adj is None else adj
    n = len(topology.modules)
    tree = rooted_tree(topology, topology.modules[0], adj)
    size = {v: 1 for v in tree.order}
    for v in reversed(tree.order):  # leaves first: heights 1, 2, ... H
        p = tree.parent[v]
        if p is not None:
            size[p] += size[v]
    cn = {}
    for v in topology.modules:
        counts = {f: 0 for f in Face}
        for f, u, _ in adj[v]:
            counts[f] = size[u] if tree.parent.get(u) == v else n - size[v]
        cn[v] = counts
    return cn


def find_root(topology: Topology, adj: dict | None = None) -> tuple:
    """Algorithm 1: the root tau with ``CN^tau(c) <= |V|/2`` for all c.

    Returns
    -------
    (root, cn, tree) : tuple
        The root module id, the CN table and the tree rooted at tau.
    """
    adj = adjacency(topology) if adj is None else adj
    cn = connector_counts(topology, adj)
    n = len(topology.modules)
    centres = [v for v in topology.modules if all(2 * k <= n for k in cn[v].values())]
    trees = [rooted_tree(topology, v, adj) for v in centres]
    best = min(trees, key=lambda t: (t.height, id_key(t.root)))
    return best.root, cn, best
