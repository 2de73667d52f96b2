"""Sparse factorizations of the shifted spring Hessian, for :mod:`netfrac.minimize.newton`.

The Hessian's sparsity is fixed by the network: every bond, intact or not,
keeps its four d x d blocks in one lower-triangular pattern over the
coordinates Newton moves (frozen coordinates removed), plus the diagonal
for the Levenberg-Marquardt shift.  A broken bond only puts zeros there, so
the fill-reducing ordering and the symbolic analysis are done once per
network and reused by every factorization of the run.

Two solvers, chosen by name (``ProtocolOptions.newton_solver``):

- ``"cholmod"``: CHOLMOD's supernodal Cholesky (LL^T) as the ``cvxopt``
  wheel bundles it (``pip install "netfrac[newton]"``): symbolic analysis
  once, numeric factorization per Newton step.  A matrix that is not
  positive definite raises :class:`FactorizationFailed` (the caller raises
  the shift).
- ``"superlu"``: SciPy's SuperLU, always there: symmetric mode, minimum
  degree on A^T + A, diagonal pivots only.  Threshold pivoting
  (``diag_pivot_thresh > 0``) was measured to wreck the ordering on
  sub-isostatic networks (L = 256, p = 0.65: 24.8 s and 51 M fill against
  1.0 s and 8.6 M); a zero pivot raises :class:`FactorizationFailed`.

Measured on the project's 2-core VM (one core), a strain step's Hessian
(L = 256, 131 072 coordinates): CHOLMOD 0.13-0.35 s numeric (0.1 s
symbolic, once; building the pattern in NumPy 0.5-1.5 s, once), SuperLU
1.0-2.7 s; at L = 512, CHOLMOD 1.9 s.  CHOLMOD's own ordering (AMD here:
cvxopt's CHOLMOD has no METIS) was as good as a geometric nested dissection
of the lattice tried against it (0.23 against 0.33 s at L = 256, 1.9
against 2.0 s at L = 512), so no ordering of ours is used.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError

#: names :func:`make_solver` knows (``ProtocolOptions.newton_solver``'s choices)
NEWTON_SOLVERS = ("cholmod", "superlu")


class FactorizationFailed(ArithmeticError):
    """The shifted Hessian could not be factorized (not positive definite for
    Cholesky, a zero pivot for LU): the Newton step raises its shift."""


class HessianPattern:
    """The lower-triangular CSC pattern of the Hessian on the kept coordinates.

    ``rows``, ``cols``: (M, 4 d^2) flat coordinates of every entry of every
    bond's four blocks (as :class:`netfrac.minimize.newton.NewtonWorkspace`
    builds them); ``keep``: bool (N d,), the coordinates that move.
    ``slot[b, k]`` is where entry k of bond b lands in the CSC data (-1 for
    entries above the diagonal or on a frozen coordinate); ``diag`` the
    slots of the diagonal.
    """

    def __init__(self, rows: np.ndarray, cols: np.ndarray, keep: np.ndarray):
        keep = np.asarray(keep, bool)
        index = np.full(keep.size, -1, np.int64)
        self.n = n = int(keep.sum())
        index[keep] = np.arange(n)
        r = index[rows.reshape(-1)]
        c = index[cols.reshape(-1)]
        lower = (r >= 0) & (c >= 0) & (r >= c)
        rr = np.concatenate([r[lower], np.arange(n)])
        cc = np.concatenate([c[lower], np.arange(n)])
        # one key per entry, column-major as CSC stores it
        keys = np.unique(cc * n + rr)
        self.indptr = np.searchsorted(keys, np.arange(n + 1) * n).astype(np.int64)
        self.indices = (keys % n).astype(np.int64)
        self.columns = (keys // n).astype(np.int64)
        slot = np.full(r.size, -1, np.int64)
        slot[lower] = np.searchsorted(keys, c[lower] * n + r[lower])
        self.slot = slot.reshape(rows.shape)
        self.diag = np.searchsorted(keys, np.arange(n, dtype=np.int64) * (n + 1))
        self.keep = keep
        self.nnz = keys.size

    def values(self, blocks: np.ndarray, bonds: np.ndarray, shift: float) -> np.ndarray:
        """CSC data of sum over ``bonds`` of their block entries ``blocks``
        ((m, 4 d^2), signs included), plus ``shift`` on the diagonal."""
        s = self.slot[bonds]
        m = s >= 0
        v = np.bincount(s[m], weights=blocks[m], minlength=self.nnz)
        v[self.diag] += shift
        return v

    def lower(self, values: np.ndarray):
        """The lower triangle with ``values`` as a SciPy CSC matrix."""
        import scipy.sparse as sp  # here, so that importing the protocol stays light

        return sp.csc_matrix((values, self.indices, self.indptr), shape=(self.n, self.n))


class _SuperLU:
    name = "superlu"

    def __init__(self, pattern: HessianPattern):
        self.pattern = pattern
        self._lu = None

    def factor(self, values: np.ndarray) -> None:
        import scipy.sparse as sp
        from scipy.sparse.linalg import splu

        low = self.pattern.lower(values)
        full = (low + sp.tril(low, -1).T).tocsc()
        try:
            self._lu = splu(full, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                            options={"SymmetricMode": True})
        except RuntimeError as exc:  # exactly singular
            self._lu = None
            raise FactorizationFailed(str(exc)) from None

    def solve(self, b: np.ndarray) -> np.ndarray:
        x = self._lu.solve(np.ascontiguousarray(b, np.float64))
        if not np.all(np.isfinite(x)):
            raise FactorizationFailed("non-finite solution (a tiny pivot)")
        return x


class _Cholmod:
    name = "cholmod"

    def __init__(self, pattern: HessianPattern):
        import cvxopt
        from cvxopt import cholmod

        self._cvxopt = cvxopt
        self._cholmod = cholmod
        self.pattern = pattern
        p = pattern
        # int64 index matrices from NumPy's buffers ('i' is C long): 5x faster than lists
        self._matrix = cvxopt.spmatrix(cvxopt.matrix(np.ones(p.nnz)), cvxopt.matrix(p.indices),
                                       cvxopt.matrix(p.columns), (p.n, p.n))
        # cvxopt keeps an spmatrix in CSC order: values assigned later land in our slots
        if not (np.array_equal(np.asarray(self._matrix.I).ravel(), p.indices)
                and np.array_equal(np.asarray(self._matrix.J).ravel(), p.columns)):
            raise RuntimeError("cvxopt reordered the Hessian pattern")  # pragma: no cover
        self._set_options()
        self._factor = cholmod.symbolic(self._matrix, uplo="L")

    def _set_options(self):
        # module-wide settings in cvxopt: set before every call that reads them
        o = self._cholmod.options
        o["supernodal"] = 2
        o["postorder"] = True

    def factor(self, values: np.ndarray) -> None:
        self._matrix.V = self._cvxopt.matrix(np.ascontiguousarray(values, np.float64))
        self._set_options()
        try:
            self._cholmod.numeric(self._matrix, self._factor)
        except ArithmeticError as exc:  # not positive definite
            raise FactorizationFailed(f"not positive definite (column {exc})") from None

    def solve(self, b: np.ndarray) -> np.ndarray:
        x = self._cvxopt.matrix(np.array(b, np.float64))
        self._cholmod.solve(self._factor, x)
        return np.asarray(x).ravel()


def cholmod_available() -> bool:
    try:
        import cvxopt.cholmod  # noqa: F401
    except ImportError:
        return False
    return True


def check_solver(name: str) -> None:
    """ParameterError naming ``newton-solver`` for an unknown name, or for
    ``"cholmod"`` where cvxopt is not installed."""
    if name not in NEWTON_SOLVERS:
        raise ParameterError("newton-solver", f"must be one of {NEWTON_SOLVERS} (got {name!r})")
    if name == "cholmod" and not cholmod_available():
        raise ParameterError(
            "newton-solver",
            "'cholmod' needs cvxopt (CHOLMOD), which is not installed here; install it with "
            "pip install 'netfrac[newton]', or use newton-solver 'superlu' (SciPy, slower)",
        )


def make_solver(name: str, pattern: HessianPattern):
    """The factorization object called ``name`` over ``pattern``: ``factor(values)``
    (raises :class:`FactorizationFailed`) and ``solve(b)``."""
    check_solver(name)
    return _Cholmod(pattern) if name == "cholmod" else _SuperLU(pattern)
