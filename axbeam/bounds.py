"""Bounds of a scene expression over time intervals (interval arithmetic through axbeam.expr's `lib`).

A prescribed l(t) is checked on a grid of times (axbeam/scene.py); a motion can leave (0, l0]
between two grid points (a narrow spike) where neither the grid nor an integrator's steps look.
`find_outside` encloses l on every grid interval, bisects the intervals whose enclosure leaves
the allowed range and evaluates l at their midpoints: a midpoint outside is a proof that the
motion leaves the range (no false alarm); an interval still undecided after the depth budget
(an enclosure that overestimates, e.g. at a maximum that touches l0) is let pass.

The enclosures use numpy's round-to-nearest arithmetic (not outward rounding): they may miss a
range by a few ulps, far below the check's tolerance.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Interval", "find_outside"]


def _clean(lo, hi):
    """NaN bounds (inf - inf, 0 * inf, sqrt of a negative) mean "anything"."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return np.where(np.isnan(lo), -np.inf, lo), np.where(np.isnan(hi), np.inf, hi)


class _Maybe:
    """A comparison of intervals: where it surely holds and where it possibly holds."""

    def __init__(self, sure, possible):
        self.sure, self.possible = np.asarray(sure, bool), np.asarray(possible, bool)


class Interval:
    """lo <= x <= hi, elementwise over arrays (one entry per time interval)."""

    __array_priority__ = 1000  # numpy scalars defer to Interval's reflected operators

    def __init__(self, lo, hi=None):
        self.lo, self.hi = _clean(lo, lo if hi is None else hi)

    @staticmethod
    def of(x) -> "Interval":
        return x if isinstance(x, Interval) else Interval(x)

    def __add__(self, o):
        o = Interval.of(o)
        return Interval(self.lo + o.lo, self.hi + o.hi)

    __radd__ = __add__

    def __sub__(self, o):
        o = Interval.of(o)
        return Interval(self.lo - o.hi, self.hi - o.lo)

    def __rsub__(self, o):
        return Interval.of(o) - self

    def __neg__(self):
        return Interval(-self.hi, -self.lo)

    def __pos__(self):
        return self

    def __mul__(self, o):
        o = Interval.of(o)
        p = np.stack(np.broadcast_arrays(self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi))
        if np.isnan(p).any():  # 0 * inf: anything
            return Interval(
                np.where(np.isnan(p).any(0), np.nan, p.min(0)), np.where(np.isnan(p).any(0), np.nan, p.max(0))
            )
        return Interval(p.min(0), p.max(0))

    __rmul__ = __mul__

    def __truediv__(self, o):
        o = Interval.of(o)
        zero = (o.lo <= 0) & (o.hi >= 0)
        inv = Interval(
            np.where(zero, -np.inf, 1 / np.where(zero, 1.0, o.hi)),
            np.where(zero, np.inf, 1 / np.where(zero, 1.0, o.lo)),
        )
        return self * inv

    def __rtruediv__(self, o):
        return Interval.of(o) / self

    def __pow__(self, o):
        if not isinstance(o, Interval) and np.ndim(o) == 0 and float(o) == round(float(o)) and abs(o) < 2**31:
            k = int(o)
            if k == 0:
                return Interval(np.ones_like(self.lo))
            if k < 0:
                return 1.0 / (self**-k)
            a, b = self.lo**k, self.hi**k
            if k % 2:
                return Interval(a, b)
            inside = (self.lo <= 0) & (self.hi >= 0)
            return Interval(np.where(inside, 0.0, np.minimum(a, b)), np.maximum(a, b))
        return exp(Interval.of(o) * log(self))  # x**y = exp(y log x), x > 0

    def __rpow__(self, o):
        return Interval.of(o) ** self

    def _compare(self, o, strict: bool, less: bool) -> _Maybe:
        o = Interval.of(o)
        a, b = (self, o) if less else (o, self)  # a < b (or <=)
        if strict:
            return _Maybe(a.hi < b.lo, a.lo < b.hi)
        return _Maybe(a.hi <= b.lo, a.lo <= b.hi)

    def __lt__(self, o):
        return self._compare(o, True, True)

    def __le__(self, o):
        return self._compare(o, False, True)

    def __gt__(self, o):
        return self._compare(o, True, False)

    def __ge__(self, o):
        return self._compare(o, False, False)

    __hash__ = None


def _monotone(f, x, increasing=True):
    x = Interval.of(x)
    with np.errstate(all="ignore"):
        a, b = f(x.lo), f(x.hi)
    return Interval(a, b) if increasing else Interval(b, a)


def exp(x):
    return _monotone(np.exp, x)


def log(x):
    x = Interval.of(x)
    with np.errstate(all="ignore"):
        return Interval(np.where(x.lo > 0, np.log(np.maximum(x.lo, 0)), np.nan), np.log(np.maximum(x.hi, 0)))


def tanh(x):
    return _monotone(np.tanh, x)


def sqrt(x):
    x = Interval.of(x)
    with np.errstate(all="ignore"):
        return Interval(np.where(x.lo >= 0, np.sqrt(np.maximum(x.lo, 0)), np.nan), np.sqrt(x.hi))


def cos(x):
    x = Interval.of(x)
    with np.errstate(all="ignore"):
        a, b = np.cos(x.lo), np.cos(x.hi)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        top = np.ceil(x.lo / (2 * math.pi)) * 2 * math.pi <= x.hi  # a 2 pi k inside
        bottom = np.ceil((x.lo - math.pi) / (2 * math.pi)) * 2 * math.pi + math.pi <= x.hi
        wide = ~np.isfinite(x.lo) | ~np.isfinite(x.hi) | (x.hi - x.lo >= 2 * math.pi)
    return Interval(np.where(bottom | wide, -1.0, lo), np.where(top | wide, 1.0, hi))


def sin(x):
    return cos(Interval.of(x) - math.pi / 2)


def fabs(x):
    x = Interval.of(x)
    return Interval(np.where(x.lo >= 0, x.lo, np.where(x.hi <= 0, -x.hi, 0.0)), np.maximum(np.abs(x.lo), np.abs(x.hi)))


def fmin(x, y):
    x, y = Interval.of(x), Interval.of(y)
    return Interval(np.minimum(x.lo, y.lo), np.minimum(x.hi, y.hi))


def fmax(x, y):
    x, y = Interval.of(x), Interval.of(y)
    return Interval(np.maximum(x.lo, y.lo), np.maximum(x.hi, y.hi))


def if_else(c, a, b):
    a, b = Interval.of(a), Interval.of(b)
    if not isinstance(c, _Maybe):
        c = _Maybe(c, c)
    lo = np.where(c.sure, a.lo, np.where(c.possible, np.minimum(a.lo, b.lo), b.lo))
    hi = np.where(c.sure, a.hi, np.where(c.possible, np.maximum(a.hi, b.hi), b.hi))
    return Interval(lo, hi)


def logic_and(c, d):
    c = c if isinstance(c, _Maybe) else _Maybe(c, c)
    d = d if isinstance(d, _Maybe) else _Maybe(d, d)
    return _Maybe(c.sure & d.sure, c.possible & d.possible)


class _Lib:
    """The `lib` that axbeam.expr's closures call (as they call numpy or casadi)."""

    exp, log, tanh, sqrt, cos, sin, fabs, fmin, fmax, if_else, logic_and = (
        staticmethod(f) for f in (exp, log, tanh, sqrt, cos, sin, fabs, fmin, fmax, if_else, logic_and)
    )


LIB = _Lib()


def find_outside(expr, grid: np.ndarray, low: float, high: float, depth: int = 48, most: int = 2048):
    """(t, value) with expr(t) outside [low, high] or not finite, t inside a grid interval, or None.

    The intervals whose enclosure leaves [low, high] are halved up to `depth` times, keeping at
    most `most` of them (the ones that leave it furthest) per level: a bounded cost."""
    a, b = grid[:-1], grid[1:]
    for _ in range(depth):
        if a.size == 0:
            return None
        with np.errstate(all="ignore"):
            try:
                enc = Interval.of(expr(Interval(a, b), LIB))
            except (TypeError, ValueError, ArithmeticError):
                return None  # an expression the enclosure cannot follow: the grid check stands
            lo, hi = np.broadcast_to(enc.lo, a.shape), np.broadcast_to(enc.hi, a.shape)
        excess = np.maximum(low - lo, hi - high)
        keep = np.nonzero(excess > 0)[0]
        if keep.size == 0:
            return None
        if keep.size > most:
            keep = keep[np.argsort(-excess[keep])[:most]]
        a, b = a[keep], b[keep]
        m = 0.5 * (a + b)
        with np.errstate(all="ignore"):
            v = np.broadcast_to(np.asarray(expr(m, np), float), m.shape)
        bad = ~((v >= low) & (v <= high))
        if bad.any():
            i = int(np.argmax(np.where(bad, np.where(np.isfinite(v), np.abs(v - np.clip(v, low, high)), np.inf), -1)))
            return float(m[i]), float(v[i])
        split = (m > a) & (m < b)  # intervals as narrow as the float grid end here
        a, b = np.concatenate([a[split], m[split]]), np.concatenate([m[split], b[split]])
    return None
