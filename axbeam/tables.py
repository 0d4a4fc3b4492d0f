"""Tabulated drives: `[motion] F_table = "file.csv"` (t,F), `l_table` (t,l) and `[hub] torque_table`
(t,tau) as functions of t (a wider CSV is read for its named column: optimize's control.csv t,F,tau).

A `Tabulated` is called like an `Expression` (`f(t, lib=numpy)` or with a casadi MX `t`), and
the runtime's glue uses `symbolic(t, p)` with the table as data in its parameter vector
(`params()`), so a new table of the same size compiles nothing.

Interpolation:
  F_interp = "linear"  F(t) piecewise linear between rows (the default)
  F_interp = "zoh"     F(t) = F_k on [t_k, t_{k+1}) (zero-order hold; the last row closes the
                       last interval)
  l_table              a C² cubic spline (scipy's CubicSpline, not-a-knot ends); U and dU/dt are
                       its first and second derivatives (dU/dt is continuous, piecewise linear)
"""

from __future__ import annotations

import io
import os
import re
import stat
from pathlib import Path

import numpy

from axbeam.errors import SceneError

__all__ = ["Tabulated", "read_table", "read_bounded", "decode_text", "INTERP", "MAX_TABLE_BYTES", "MAX_TABLE_ROWS"]

INTERP = ("linear", "zoh")
MAX_TABLE_BYTES = 50_000_000  # a table file (a million rows of two full-precision numbers)
MAX_TABLE_ROWS = 1_000_000


class NotAFile(SceneError):
    """A path that names a FIFO, socket or folder (read_bounded)."""


def read_bounded(path, most: int, what: str) -> bytes:
    """At most most + 1 bytes of the file at path (a caller refuses more than `most`).

    Opened without blocking and checked with fstat first: a FIFO (which would block until a
    writer comes, or forever), a socket or a folder is refused with a NotAFile (a SceneError)
    whose message starts with `what` (e.g. "scene file x.toml"); a character device (/dev/zero)
    is read as far as the bound. FileNotFoundError and other OSErrors propagate."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise NotAFile(f"{what} is a folder, not a file")
        if not (stat.S_ISREG(mode) or stat.S_ISCHR(mode) or stat.S_ISBLK(mode)):
            kind = (
                "a FIFO (named pipe)"
                if stat.S_ISFIFO(mode)
                else "a socket"
                if stat.S_ISSOCK(mode)
                else "not a regular file"
            )
            raise NotAFile(f"{what} is {kind}, not a regular file (save its contents to a file and give that)")
        os.set_blocking(fd, True)
        chunks, size = [], 0
        while size <= most:
            chunk = os.read(fd, min(1 << 20, most + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        return b"".join(chunks)
    finally:
        os.close(fd)


def decode_text(raw: bytes) -> str:
    """UTF-8 text with a leading byte-order mark dropped (as Python's "utf-8-sig" codec and careful
    CSV and TOML readers do: Windows editors write one); UnicodeDecodeError for anything else,
    and for a NUL byte (a binary file, not text)."""
    text = raw.decode("utf-8-sig")
    if "\x00" in text:
        raise UnicodeDecodeError("utf-8", raw, text.index("\x00"), text.index("\x00") + 1, "a NUL byte: not text")
    return text


class Tabulated:
    """One column of a t,value table as a function of t (kind "linear", "zoh" or "spline")."""

    uses_t = True

    def __init__(self, path: Path, key: str, t: numpy.ndarray, v: numpy.ndarray, kind: str):
        self.path, self.key, self.kind = Path(path), key, kind
        self.t, self.v = numpy.asarray(t, float), numpy.asarray(v, float)
        self.text = f"{self.path.name} ({kind})"
        if kind == "spline":
            from scipy.interpolate import CubicSpline

            self.spline = CubicSpline(self.t, self.v)

    def __repr__(self) -> str:
        return f"Tabulated({str(self.path)!r}, {self.kind!r})"

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, Tabulated)
            and self.kind == other.kind
            and numpy.array_equal(self.t, other.t)
            and numpy.array_equal(self.v, other.v)
        )

    def __hash__(self) -> int:
        return hash((self.kind, self.t.tobytes(), self.v.tobytes()))

    # ------------------------------------------------------------------ numpy
    def __call__(self, t, lib=numpy):
        if lib is not numpy:
            import casadi

            return self.symbolic(t, casadi.MX(casadi.DM(self.params())))
        return self.derivatives(t)[0] if self.kind == "spline" else self._numpy(t)

    def _numpy(self, t):
        scalar = numpy.ndim(t) == 0
        t = numpy.asarray(t, float)
        if self.kind == "linear":
            out = numpy.interp(t, self.t, self.v)
        else:
            out = self.v[numpy.clip(numpy.searchsorted(self.t, t, "right") - 1, 0, self.t.size - 2)]
        return float(out) if scalar else out

    def derivatives(self, t):
        """(value, d/dt, d²/dt²) by numpy (spline: the spline's own derivatives)."""
        t = numpy.asarray(t, float)
        if self.kind == "spline":
            return tuple(numpy.asarray(self.spline(t, d), float) for d in range(3))
        return numpy.asarray(self._numpy(t), float), numpy.zeros_like(t), numpy.zeros_like(t)

    # ------------------------------------------------------------------ casadi
    def params(self) -> numpy.ndarray:
        """The table as a parameter vector: the times, then the values (spline: its cubic
        coefficients per interval, highest power first, as scipy's PPoly holds them)."""
        data = self.spline.c.ravel() if self.kind == "spline" else self.v
        return numpy.r_[self.t, data]

    def symbolic(self, t, p):
        """The interpolant at a casadi MX t with the table in the MX vector p (laid out as params())."""
        import casadi

        N = self.t.size
        g = p[:N]
        i = casadi.low(g, t)  # g[i] <= t < g[i+1], clamped to [0, N - 2]
        if self.kind == "zoh":
            return p[N + i]
        s = t - g[i]
        if self.kind == "linear":
            return p[N + i] + (p[N + i + 1] - p[N + i]) * s / (g[i + 1] - g[i])
        M = N - 1
        c = [p[N + k * M + i] for k in range(4)]
        return ((c[0] * s + c[1]) * s + c[2]) * s + c[3]


def read_table(path: Path, key: str, column: str) -> tuple[numpy.ndarray, numpy.ndarray]:
    """The columns t and `column` of a CSV file (header t,column, or a wider one naming column once:
    the others are not read), checked; a SceneError (one line, naming `key`)
    when the file is missing, too large, has another header, a non-number, a non-finite value,
    fewer than 2 rows or times that do not strictly increase."""
    header = f"t,{column}"
    try:
        raw = read_bounded(path, MAX_TABLE_BYTES, f"`{key}`: {Path(path).name}")
    except FileNotFoundError:
        raise SceneError(f"`{key}`: file not found: {path}") from None
    except OSError as exc:
        raise SceneError(f"`{key}`: cannot read {path}: {exc.strerror or exc}") from None
    if len(raw) > MAX_TABLE_BYTES:
        raise SceneError(
            f"`{key}`: {path.name} is larger than {MAX_TABLE_BYTES} bytes, the most a table may be "
            f"(docs/scenes.md, Limits)"
        )
    try:
        text = decode_text(raw)
    except UnicodeDecodeError:
        raise SceneError(f"`{key}`: {path.name} is not a UTF-8 text file (a CSV with header {header!r})") from None
    first, _, body = text.partition("\n")
    names = first.strip().replace(" ", "").split(",")
    # t,column, or a wider table naming column once after t (optimize's control.csv t,F,tau)
    if names[0] != "t" or names.count(column) != 1:
        raise SceneError(
            f"`{key}`: {path} must start with the header line {header!r} (or a wider one that starts with t and "
            f"names {column!r} once; its first line is something else; the file's contents are not shown)"
        )
    width, use = len(names), names.index(column)
    count, cols = ("two", f"t,{column}") if width == 2 else (str(width), "(its header's columns)")  # no file text shown
    if body.count("\n") > MAX_TABLE_ROWS:
        raise SceneError(f"`{key}`: {path.name} has more than {MAX_TABLE_ROWS} rows, the most a table may have")
    try:
        data = numpy.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, dtype=float)
    except ValueError as exc:
        found = re.search(r"at row (\d+)", str(exc))  # numpy's message quotes the text: only the row
        where = f" (row {int(found.group(1)) + 1} is not)" if found else ""
        raise SceneError(f"`{key}`: {path} must hold {count} numbers per row, {cols}{where}") from None
    if data.shape[0] < 2 or data.shape[1] != width:
        raise SceneError(
            f"`{key}`: {path.name} must hold at least 2 rows of {count} numbers {cols} "
            f"(got {data.shape[0]} rows of {data.shape[1] if data.size else 0})"
        )
    data = data[:, [0, use]]
    bad = ~numpy.isfinite(data)
    if bad.any():
        row = int(bad.any(axis=1).argmax())
        raise SceneError(f"`{key}`: {path.name} row {row + 1} is not finite ({data[row, 0]!r}, {data[row, 1]!r})")
    t = data[:, 0]
    step = numpy.diff(t)
    if not (step > 0).all():
        row = int((step <= 0).argmax()) + 2
        raise SceneError(
            f"`{key}`: the times in {path.name} must increase strictly (row {row}: t = "
            f"{t[row - 1]!r} after {t[row - 2]!r})"
        )
    return t, data[:, 1]


def load_tabulated(value, key: str, column: str, kind: str, folder: Path, t_end: float) -> Tabulated:
    """The table file `value` (relative to `folder`, the scene file's), covering [0, t_end]."""
    path = Path(value)
    if not path.is_absolute():
        path = folder / path
    t, v = read_table(path, key, column)
    if t[0] > 0 or t[-1] < t_end * (1 - 1e-12):
        raise SceneError(
            f"`{key}`: {path.name} must cover [0, t_end] = [0, {t_end!r}] (its times run from {t[0]!r} to {t[-1]!r})"
        )
    if kind == "spline" and t.size < 4:
        raise SceneError(f"`{key}`: {path.name} needs at least 4 rows for its cubic spline (got {t.size})")
    return Tabulated(path.resolve(), key, t, v, kind)
