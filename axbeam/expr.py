"""Safe expressions in `t` for scene files: parsed with `ast`, never eval'd.

The grammar is a whitelist: numbers, the names `t` and `pi`, the functions
`sin cos exp sqrt tanh abs` (one argument), `min max` (two), `where(cond, a, b)`
with a comparison `< <= > >=` (or a chain of them) as cond, `+ - * / **`, unary
minus/plus and parentheses. A parsed expression is a small closure tree that
evaluates against `numpy` (vectorised over arrays) or `casadi` (t an SX/MX
symbol, giving a casadi expression to differentiate: `min max abs where` become
`fmin fmax fabs if_else`, whose derivative takes one side at a kink).
"""

from __future__ import annotations

import ast
import math
import operator
from typing import Any, Callable

import numpy

from axbeam.errors import SceneError

__all__ = ["Expression", "parse_expression", "ALLOWED"]

ALLOWED = (
    "numbers, t, pi, sin, cos, exp, sqrt, tanh, abs, min(a, b), max(a, b), "
    "where(cond, a, b) with cond a comparison (< <= > >=), + - * / **, unary -, parentheses"
)
FUNCTIONS = {"sin": 1, "cos": 1, "exp": 1, "sqrt": 1, "tanh": 1, "abs": 1, "min": 2, "max": 2, "where": 3}
# the names of the non-smooth functions in each library (the smooth ones have the same name in both)
_NUMPY = {"abs": numpy.abs, "min": numpy.minimum, "max": numpy.maximum, "where": numpy.where}
_CASADI = {"abs": "fabs", "min": "fmin", "max": "fmax", "where": "if_else"}
_COMPARE = {ast.Lt: operator.lt, ast.LtE: operator.le, ast.Gt: operator.gt, ast.GtE: operator.ge}
MAX_LENGTH = 2000

_BINARY = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_SYMBOLS = {
    ast.BitXor: "^ (use ** for powers)",
    ast.Mod: "%",
    ast.FloorDiv: "//",
    ast.MatMult: "@",
    ast.LShift: "<<",
    ast.RShift: ">>",
    ast.BitOr: "|",
    ast.BitAnd: "&",
    ast.Not: "not",
    ast.Invert: "~",
}

Node = Callable[[Any, Any], Any]  # (t, lib) -> value


class Expression:
    """A parsed expression; call it as `expr(t, lib=numpy)`."""

    __slots__ = ("text", "key", "uses_t", "_fn")

    def __init__(self, text: str, key: str, fn: Node, uses_t: bool):
        self.text, self.key, self._fn, self.uses_t = text, key, fn, uses_t

    def __call__(self, t, lib=numpy):
        value = self._fn(t, lib)
        if self.uses_t:
            return value
        # A constant: give it the shape / kind of t so callers can treat all alike.
        if isinstance(t, numpy.ndarray):
            return numpy.full(t.shape, value)
        if isinstance(t, (int, float, numpy.number)):
            return float(value)
        return value + 0 * t  # symbolic t (casadi): a constant expression

    def __repr__(self) -> str:
        return f"Expression({self.text!r})"

    def __str__(self) -> str:
        return self.text

    def __eq__(self, other) -> bool:
        return isinstance(other, Expression) and self.text == other.text

    def __hash__(self) -> int:
        return hash(self.text)


def kinematics(l, t):
    """(l, dl/dt, d²l/dt²) of a length given as a CasADi expression of the symbol t (MX or SX), or
    as a constant, which is lifted to t's type so that its (zero) derivatives exist. The one place
    that differentiates a motion: the runtime, the studies, the export and the validator call it."""
    import casadi

    kind = type(t)
    l = l if isinstance(l, kind) else kind(l)
    U = casadi.jacobian(l, t)
    return l, U, casadi.jacobian(U, t)


def parse_expression(text: str, key: str) -> Expression:
    """Parse `text` (the value of scene key `key`) or raise SceneError naming the key."""
    if isinstance(text, bool) or not isinstance(text, (str, int, float)):
        raise SceneError(f"`{key}` must be an expression string in t (got {text!r}); allowed: {ALLOWED}")
    text = str(text).strip()
    if not text:
        raise SceneError(f"`{key}` is an empty expression; allowed: {ALLOWED}")
    if len(text) > MAX_LENGTH:
        raise SceneError(f"`{key}` is longer than {MAX_LENGTH} characters")
    try:
        tree = ast.parse(text, mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        detail = getattr(exc, "msg", None) or type(exc).__name__
        raise SceneError(f"`{key}` does not parse: {text!r} ({detail}); allowed: {ALLOWED}") from None
    try:
        fn, uses_t = _compile(tree.body, key, text)
    except RecursionError:
        raise SceneError(f"`{key}` is nested too deeply: {text!r}") from None
    return Expression(text, key, fn, uses_t)


def _reject(key: str, text: str, what: str) -> SceneError:
    return SceneError(f"`{key}` may not use {what} (in {text!r}); allowed: {ALLOWED}")


def _compile(node: ast.AST, key: str, text: str) -> tuple[Node, bool]:
    """Return (closure, depends-on-t); constant subtrees are folded and checked finite."""
    if isinstance(node, ast.Constant):
        v = node.value
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise _reject(key, text, f"the constant {v!r}")
        v = float(v)
        return (lambda t, lib: v), False
    if isinstance(node, ast.Name):
        if node.id == "t":
            return (lambda t, lib: t), True
        if node.id == "pi":
            return (lambda t, lib: math.pi), False
        raise _reject(key, text, f"the name `{node.id}`")
    if isinstance(node, ast.BinOp):
        op = _BINARY.get(type(node.op))
        if op is None:
            raise _reject(key, text, f"the operator {_SYMBOLS.get(type(node.op), type(node.op).__name__)}")
        (a, ta), (b, tb) = _compile(node.left, key, text), _compile(node.right, key, text)
        return _fold(lambda t, lib: op(a(t, lib), b(t, lib)), ta or tb, node, key, text)
    if isinstance(node, ast.UnaryOp):
        op = _UNARY.get(type(node.op))
        if op is None:
            raise _reject(key, text, f"the operator {_SYMBOLS.get(type(node.op), type(node.op).__name__)}")
        a, ta = _compile(node.operand, key, text)
        return _fold(lambda t, lib: op(a(t, lib)), ta, node, key, text)
    if isinstance(node, ast.Call):
        name = node.func.id if isinstance(node.func, ast.Name) else None
        if name not in FUNCTIONS:
            shown = name or ast.unparse(node.func)
            raise _reject(key, text, f"a call to `{shown}`")
        count = FUNCTIONS[name]
        if node.keywords or len(node.args) != count or any(isinstance(a, ast.Starred) for a in node.args):
            words = {1: "one argument", 2: "two arguments", 3: "three arguments (cond, a, b)"}[count]
            raise SceneError(f"`{key}`: `{name}` takes exactly {words} (in {text!r})")
        if name == "where":
            if not isinstance(node.args[0], ast.Compare):
                raise SceneError(
                    f"`{key}`: the first argument of `where` must be a comparison such as "
                    f"`t < 1` (< <= > >=) (in {text!r})"
                )
            parts = [_condition(node.args[0], key, text)] + [_compile(a, key, text) for a in node.args[1:]]
        else:
            parts = [_compile(a, key, text) for a in node.args]
        fns, uses = [f for f, _ in parts], any(u for _, u in parts)
        return _fold(lambda t, lib: _function(lib, name)(*(f(t, lib) for f in fns)), uses, node, key, text)
    what = {
        ast.Attribute: "attribute access",
        ast.Subscript: "subscripts",
        ast.Compare: "comparisons outside the first argument of where(cond, a, b)",
        ast.BoolOp: "`and`/`or`",
        ast.Lambda: "lambda",
    }
    raise _reject(key, text, what.get(type(node), f"`{type(node).__name__}`"))


def _function(lib, name: str):
    if name not in _NUMPY:
        return getattr(lib, name)
    return _NUMPY[name] if lib is numpy else getattr(lib, _CASADI[name])


def _condition(node: ast.Compare, key: str, text: str) -> tuple[Node, bool]:
    """A comparison or a chain of them (`0 < t <= 1`): numpy bool arrays or casadi 0/1 expressions."""
    ops = [_COMPARE.get(type(op)) for op in node.ops]
    if None in ops:
        bad = next(op for op in node.ops if type(op) not in _COMPARE)
        raise _reject(key, text, f"the comparison {type(bad).__name__} (only < <= > >=)")
    terms = [_compile(x, key, text) for x in [node.left, *node.comparators]]
    fns, uses = [f for f, _ in terms], any(u for _, u in terms)

    def cond(t, lib):
        values = [f(t, lib) for f in fns]
        out = None
        for op, a, b in zip(ops, values, values[1:]):
            c = op(a, b)
            out = c if out is None else (numpy.logical_and(out, c) if lib is numpy else lib.logic_and(out, c))
        return out

    return cond, uses


def _fold(fn: Node, uses_t: bool, node: ast.AST, key: str, text: str) -> tuple[Node, bool]:
    if uses_t:
        return fn, True
    with numpy.errstate(all="ignore"):
        try:
            v = float(fn(None, numpy))
        except (ArithmeticError, ValueError, TypeError):
            v = math.nan
    if not math.isfinite(v):
        raise SceneError(f"`{key}`: `{ast.unparse(node)}` is not a finite number (in {text!r})")
    return (lambda t, lib: v), False
