"""Chebyshev interpolants of functions of l (roots, shape integrals) on [a, b]."""

from __future__ import annotations

import numpy as np
from numpy.polynomial import chebyshev as C
from scipy.fft import dct


# OpenBLAS runs a product of at most this many multiply-adds (rows x inner x columns) on one thread
# (its threshold, 4 x 65536). Threaded, the small products of a run waited for each other on a busy
# 2-core machine: the frame's 512 x 40 x 256 took 4-15 ms instead of 0.27 ms, the coefficient
# table's 401 x 18 x 214 at the output rows 11 ms instead of 0.2 ms. Row pieces give the same bits.
SERIAL_PRODUCT = 4 * 65536


def serial_matmul(A: np.ndarray, B: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """A @ B (2-d) in row pieces of at most SERIAL_PRODUCT multiply-adds each."""
    rows = max(1, SERIAL_PRODUCT // max(1, B.size))
    if A.shape[0] <= rows:
        return np.matmul(A, B, out=out)
    if out is None:
        out = np.empty((A.shape[0], B.shape[1]), np.result_type(A, B))
    for r in range(0, A.shape[0], rows):
        np.matmul(A[r : r + rows], B, out=out[r : r + rows])
    return out


class ChebTable:
    """Chebyshev interpolant in x = (2l - a - b)/(b - a), one common degree for all columns.

    coefficients: (k, degree+1) so that column j is chebval(x, coefficients[j]).
    """

    achieved = None  # the tolerance a fit reached (tol, or a noise floor above it)

    def __init__(self, a, b, coefficients, scalar=False):
        self.a, self.b = float(a), float(b)
        self.coefficients = np.atleast_2d(np.asarray(coefficients, float))
        self.scalar = scalar

    @property
    def degree(self):
        return self.coefficients.shape[1] - 1

    @classmethod
    def fit(cls, func, a, b, tol=1e-13, max_degree=256, scale=None, atol=0.0):
        """Chebyshev-Lobatto sampling on 2^p + 1 nested points (evaluations reused),
        doubled until the chopped interpolant reproduces func at the next level's new
        points to tol relative to each column's max magnitude (or to `scale`, a
        callable giving each column's natural size, for columns that cancel to ~0),
        plus atol (an absolute floor, e.g. for columns that are analytically zero and
        numerically rounding noise). Common degree: the max over columns of the
        per-column chopped degree."""
        a, b = float(a), float(b)
        vals, N, prev, last = None, 8, None, None
        while True:
            x = np.cos(np.pi * np.arange(N + 1) / N)
            l = 0.5 * (a + b) + 0.5 * (b - a) * x
            if vals is None:
                y = np.asarray(func(l), float)
                scalar = y.ndim == 1
                vals = y.reshape(N + 1, -1)
            else:  # reuse the old points (even indices)
                ynew = np.asarray(func(l[1::2]), float).reshape(N // 2, -1)
                v = np.empty((N + 1, vals.shape[1]))
                v[0::2], v[1::2] = vals, ynew
                if prev is not None:  # the previous interpolant, checked at new points
                    # the previous interpolant at the new points, as one matrix product (numpy's
                    # chebval loops over the degree on (columns x points) arrays: 3 s at n = 60)
                    T = C.chebvander(prev.x(l[1::2]), prev.degree)
                    err = np.abs(T @ prev.coefficients.T - ynew)
                    size = np.maximum(np.abs(v).max(axis=0), 1e-300)
                    if scale is not None:
                        size = np.maximum(size, scale())
                    ratio = float(np.max(err.max(axis=0) / (tol * size + atol)))
                    if ratio <= 1.0:
                        prev.achieved = tol
                        return prev
                    # a noise floor (the evaluations themselves scatter, e.g. shape integrals of
                    # a very heavy tip): no progress from doubling, within 1000 x tol. Accept it,
                    # chopped at the floor, and say how close it came (`achieved`).
                    if last is not None and ratio > 0.5 * last and ratio < 1e3:
                        out = cls._chopped(a, b, v, N, 2 * ratio * tol, atol, scale, scalar)
                        out.achieved = ratio * tol
                        return out
                    last = ratio
                vals = v
            prev = cls._chopped(a, b, vals, N, tol, atol, scale, scalar)
            if N >= max_degree:
                raise ValueError(f"ChebTable.fit: tol {tol} not reached with degree {N}")
            N *= 2

    @classmethod
    def _chopped(cls, a, b, vals, N, tol, atol, scale, scalar):
        """The interpolant of vals at the N + 1 Lobatto points, trailing coefficients below tol/10
        of each column's scale dropped (one common degree: the max over columns)."""
        # interpolation at the Lobatto points x_j = cos(pi j / N) is a DCT-I (exact, O(N log N))
        coef = dct(vals, type=1, axis=0) / N
        coef[0] /= 2
        coef[N] /= 2
        coef = coef.T  # (k, N+1)
        size = np.maximum(np.abs(vals).max(axis=0), 1e-300)
        if scale is not None:
            size = np.maximum(size, scale())
        big = np.abs(coef) > 0.1 * (tol * size[:, None] + atol)
        deg = int(np.nonzero(big.any(axis=0))[0].max()) if big.any() else 0  # last column any row needs
        return cls(a, b, coef[:, : deg + 1], scalar)

    def x(self, l):
        return (2.0 * np.asarray(l, float) - self.a - self.b) / (self.b - self.a)

    def __call__(self, l, deriv=0):
        l = np.asarray(l, float)
        c = self.coefficients.T  # (deg+1, k)
        if deriv:
            c = C.chebder(c, deriv) * (2.0 / (self.b - self.a)) ** deriv
        # one product with the Chebyshev-Vandermonde matrix: 4x faster than chebval's Clenshaw
        # loop over (k, points) arrays at the output rows
        y = serial_matmul(C.chebvander(self.x(l).ravel(), c.shape[0] - 1), c).reshape(l.shape + c.shape[1:])
        return y[..., 0] if self.scalar else y


EXACT_LENGTHS = 64  # per_length: up to this many distinct lengths are evaluated one by one


def per_length(
    basis, l, f, tol: float, atol: float, cache: dict | None = None, through_basis: bool = False
) -> np.ndarray:
    """f(x) (an array of fixed shape) at each length in l: (len(l), *shape). Once when f depends on
    l only through the basis (through_basis) and the basis does not change with l; exactly per
    distinct length for up to EXACT_LENGTHS of them; else through a Chebyshev table of f over the
    lengths' range (tol, atol; exact per length if the fit fails). `cache` (a dict) keeps the
    table for later calls within its range."""
    l = np.asarray(l, float)
    if through_basis and not getattr(basis, "depends_on_l", False):
        v = f(float(l[0]))
        return np.broadcast_to(v, (l.size, *v.shape))
    ls, inverse = np.unique(l, return_inverse=True)
    cache = {} if cache is None else cache
    found = cache.get("table")
    if ls.size > EXACT_LENGTHS and (found is None or (found and not found[0].a <= ls[0] <= ls[-1] <= found[0].b)):
        shape = f(ls[0]).shape
        try:
            cache["table"] = (
                ChebTable.fit(lambda xs: np.array([f(x).ravel() for x in xs]), ls[0], ls[-1], tol=tol, atol=atol),
                shape,
            )
        except ValueError:
            cache["table"] = False
    if ls.size <= EXACT_LENGTHS or not cache["table"]:
        return np.array([f(x) for x in ls])[inverse]
    table, shape = cache["table"]
    return np.asarray(table(l)).reshape(l.size, *shape)
