"""A calibration :class:`~calib.problem.residuals.Problem`'s Jacobian as a block Jacobian.

Globals: the free parameters and the shared radius (if fitted). Blocks: every group of sphere
centres connected by calibrated lengths (a lone sphere is a group of one; a ball bar two; a
ball plate its grid) with its touch rows and length rows, and every fixed point with its
touch rows. Only the Problem's public attributes are used (``sphere_rows``,
``sphere_of_row``, ``length_pairs``, ``point_rows``, ``point_of_row``, ``weights``,
``split``, ``residuals``, ``model.jacobian_params``, ...); the row and column order is the
Problem's (``calib/problem/residuals.py``). ``block_jacobian(p, u)`` equals ``p.jacobian(u)``
(``tests/test_blocks.py``): a new term in the Problem must be added here too -- new global
unknowns in :func:`_global_columns`.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from ..linalg.blocks import BlockFamily, BlockJacobian


def supports_blocks(problem) -> bool:
    """True when the Problem's unknowns and residuals are laid out as this module knows (not
    a model with error terms: its prior rows and gauge projection are dense-path only; nor
    lengths between fixed points or external measurements)."""
    n_glob = problem.n_free + int(problem.fit_radius)
    return (not problem.model.terms and not problem.point_lengths
            and problem.n_unknowns == n_glob + problem.n_centres + problem.n_points
            and problem.n_residuals == len(problem.sphere_rows) + len(problem.length_values)
            + 3 * len(problem.point_rows))


def global_columns(problem) -> np.ndarray:
    """Indices of the global unknowns: free parameters, then the radius (the last unknown)."""
    g = np.arange(problem.n_free)
    return np.append(g, problem.n_unknowns - 1) if problem.fit_radius else g


@dataclass(frozen=True)
class _Family:
    """One family's pattern: rows (nb, mb), cols (nb, kb); entries of sphere touches
    ``touch`` (i, b, rb, slot), of lengths ``length`` (k, b, rb, slot_a, slot_b); points:
    ``point`` True (B = -I per touch)."""

    rows: np.ndarray
    cols: np.ndarray
    touch: tuple = ()
    length: tuple = ()
    point: bool = False


def _families(keys, rows_of, cols_of, entries_of, point=False):
    """Group blocks by shape ``keys`` (nb,) -> list of _Family."""
    out = []
    for key in sorted(set(keys)):
        members = [b for b, k in enumerate(keys) if k == key]
        where = {b: j for j, b in enumerate(members)}
        touch, length = entries_of(members, where)
        out.append(_Family(np.array([rows_of[b] for b in members]),
                           np.array([cols_of[b] for b in members]), touch, length, point))
    return out


def _sphere_pattern(problem) -> list:
    """Families of the sphere groups (connected by lengths)."""
    import scipy.sparse.csgraph  # on use: `armcal --version` and small fits skip scipy

    S, ns, nf = len(problem.sphere_labels), len(problem.sphere_rows), problem.n_free
    if S == 0:
        return []
    a, b = problem.length_pairs[:, 0], problem.length_pairs[:, 1]
    graph = scipy.sparse.coo_matrix((np.ones(len(a)), (a, b)), shape=(S, S))
    n_comp, comp = scipy.sparse.csgraph.connected_components(graph, directed=False)
    spheres = [np.flatnonzero(comp == g) for g in range(n_comp)]
    touches = np.split(np.argsort(problem.sphere_of_row, kind="stable"),
                       np.cumsum(np.bincount(problem.sphere_of_row, minlength=S))[:-1])
    lengths = [[] for _ in range(n_comp)]
    for k, ak in enumerate(a):
        lengths[comp[ak]].append(k)
    rows_of, cols_of, slot = [], [], np.zeros(S, int)
    for g in range(n_comp):
        slot[spheres[g]] = np.arange(len(spheres[g]))
        rows_of.append(np.concatenate([touches[k] for k in spheres[g]]
                                      + [ns + np.array(lengths[g], int)]))
        cols_of.append((nf + 3 * spheres[g][:, None] + np.arange(3)).ravel())
    keys = [(len(rows_of[g]), len(cols_of[g])) for g in range(n_comp)]

    def entries(members, where):
        ti, tb, tr, ts = [], [], [], []
        li, lb, lr, la, lbb = [], [], [], [], []
        for g in members:
            blk = where[g]
            idx = np.concatenate([touches[k] for k in spheres[g]])
            ti.append(idx)
            tb.append(np.full(len(idx), blk))
            tr.append(np.arange(len(idx)))
            ts.append(slot[problem.sphere_of_row[idx]])
            ks = np.array(lengths[g], int)
            li.append(ks)
            lb.append(np.full(len(ks), blk))
            lr.append(len(idx) + np.arange(len(ks)))
            la.append(slot[a[ks]])
            lbb.append(slot[b[ks]])
        cat = np.concatenate
        return ((cat(ti), cat(tb), cat(tr), cat(ts)),
                (cat(li), cat(lb), cat(lr), cat(la), cat(lbb)))

    return _families(keys, rows_of, cols_of, entries)


def _point_pattern(problem) -> list:
    """Families of the fixed points (3 residual rows per touch)."""
    Q = len(problem.point_labels)
    r0 = len(problem.sphere_rows) + len(problem.length_values)
    c0 = problem.n_free + problem.n_centres
    rows_of, cols_of = [], []
    for q in range(Q):
        t = np.flatnonzero(problem.point_of_row == q)
        rows_of.append((r0 + 3 * t[:, None] + np.arange(3)).ravel())
        cols_of.append(c0 + 3 * q + np.arange(3))
    keys = [len(r) for r in rows_of]
    return _families(keys, rows_of, cols_of, lambda members, where: ((), ()), point=True)


class BlockPattern:
    """Where a Problem's blocks sit (a function of the touches only, not of u)."""

    def __init__(self, problem):
        self.gcols = global_columns(problem)
        self.families = _sphere_pattern(problem) + _point_pattern(problem)
        self.column_scales = problem.column_scales


_PATTERNS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def pattern(problem) -> BlockPattern:
    """The problem's BlockPattern (computed once per Problem)."""
    got = _PATTERNS.get(problem)
    if got is None:
        got = _PATTERNS[problem] = BlockPattern(problem)
    return got


def _global_columns(problem, tips, Jp, normals) -> np.ndarray:
    """A (m, ng) unweighted: d r / d (free parameters, radius)."""
    ns, nl = len(problem.sphere_rows), len(problem.length_values)
    nf = problem.n_free
    A = np.zeros((problem.n_residuals, nf + int(problem.fit_radius)))
    A[:ns, :nf] = np.einsum("ni,nij->nj", normals, Jp[problem.sphere_rows])
    if problem.fit_radius:
        A[:ns, nf] = -1.0
    A[ns + nl:, :nf] = Jp[problem.point_rows].reshape(-1, nf)
    return A


def _local_block(fam: _Family, normals, length_dirs) -> np.ndarray:
    """B (nb, mb, kb) unweighted of one family."""
    nb, mb = fam.rows.shape
    kb = fam.cols.shape[1]
    B = np.zeros((nb, mb, kb))
    if fam.point:
        t = np.arange(mb)
        B[:, t, t % 3] = -1.0
        return B
    B4 = B.reshape(nb, mb, kb // 3, 3)
    i, b, rb, slot = fam.touch
    B4[b, rb, slot] = -normals[i]
    k, b, rb, sa, sb = fam.length
    B4[b, rb, sa] = length_dirs[k]
    B4[b, rb, sb] = -length_dirs[k]
    return B


def block_jacobian(problem, u: np.ndarray):
    """Weighted (residuals (m,), BlockJacobian) at ``u`` -- ``problem.jacobian(u)`` in blocks."""
    params, centres, _, _ = problem.split(u)
    tips, Jp = problem.model.jacobian_params(params, problem.data.joints)
    Jp = Jp[..., problem.free]
    d = tips[problem.sphere_rows] - centres[problem.sphere_of_row]
    normals = d / np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None]
    cd = centres[problem.length_pairs[:, 0]] - centres[problem.length_pairs[:, 1]]
    length_dirs = cd / np.maximum(np.linalg.norm(cd, axis=1), 1e-300)[:, None]
    pat = pattern(problem)
    w = problem.weights
    A = _global_columns(problem, tips, Jp, normals) * w[:, None]
    fams = tuple(BlockFamily(f.rows, f.cols,
                             _local_block(f, normals, length_dirs) * w[f.rows][:, :, None])
                 for f in pat.families)
    return problem.residuals(u), BlockJacobian(A, pat.gcols, fams, problem.n_unknowns)
