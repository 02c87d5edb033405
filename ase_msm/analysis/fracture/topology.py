"""What a broken network still holds: load path, fragments, loose nodes (scipy.sparse.csgraph).

After breaks, a connected component of the surviving springs that holds no held node is a
*fragment*: it would float (a singular solve), so its nodes are held where they are and its
springs taken out of the kernel, and the report names it.  A free node whose surviving
springs no longer span its three directions (one spring, or two, or all in a plane) is
*loose*: at equilibrium its springs carry no load (a central-force node cannot balance
otherwise), so it too is held and its springs taken out; that may loosen its neighbours,
hence the repetition.  The load path is cut (the specimen *separated*) when no component
joins a grip node to a base node.
"""
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def components(n_nodes, a_p, b_p):
    """(count, label_n) of the graph of springs a_p -- b_p over ``n_nodes`` nodes."""
    graph = coo_matrix((np.ones(a_p.size, np.int8), (a_p, b_p)), shape=(n_nodes, n_nodes))
    return connected_components(graph, directed=False)


def fragments(label_n, held_n):
    """Labels of the components without a held node (sorted)."""
    anchored = np.unique(label_n[held_n])
    return np.setdiff1d(np.unique(label_n), anchored)


def joined(label_n, grip_n, base_n) -> bool:
    """True while some component holds a grip node and a base node (the load path is whole)."""
    return bool(np.intersect1d(label_n[grip_n], label_n[base_n]).size)


def loose_nodes(x_n3, a_p, b_p, free_n, P_n33, rtol=1e-8):
    """Free nodes (mask ``free_n``) with at least one spring whose springs do not span the
    directions their constraints allow (``P_n33``: ``static.newton.allowed_projectors``)."""
    n = x_n3.shape[0]
    d_p3 = x_n3[b_p] - x_n3[a_p]
    u_p3 = d_p3 / np.linalg.norm(d_p3, axis=1)[:, None]
    T_n33 = np.zeros((n, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            w_p = u_p3[:, i] * u_p3[:, j]
            T_n33[:, i, j] = T_n33[:, j, i] = np.bincount(a_p, w_p, n) + np.bincount(b_p, w_p, n)
    degree_n = np.bincount(a_p, minlength=n) + np.bincount(b_p, minlength=n)
    check = np.flatnonzero(free_n & (degree_n > 0))
    if check.size == 0:
        return check
    P_c33 = P_n33[check]
    T_c33 = P_c33 @ T_n33[check] @ P_c33
    scale = np.maximum(np.einsum("cii->c", T_c33), 1e-300)
    rank_c = np.sum(np.linalg.eigvalsh(T_c33) > rtol * scale[:, None], axis=1)
    return check[rank_c < np.rint(np.einsum("cii->c", P_c33)).astype(int)]
