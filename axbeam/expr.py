"""Safe expressions in `t` for scene files: parsed with `ast`, never eval'd.

The grammar is a whitelist: numbers, the names `t` and `pi`, the functions
`sin cos exp sqrt`, `+ - * / **`, unary minus/plus and parentheses. A parsed
expression is a small closure tree that evaluates against any namespace `lib`
providing `sin, cos, exp, sqrt, pi`: `numpy` (vectorised over arrays) or
`casadi` (t an SX/MX symbol, giving a casadi expression to differentiate).
"""

from __future__ import annotations

import ast
import math
import operator
from typing import Any, Callable

import numpy

from axbeam.errors import SceneError

__all__ = ["Expression", "parse_expression", "ALLOWED"]

ALLOWED = "numbers, t, pi, sin, cos, exp, sqrt, + - * / **, unary -, parentheses"
FUNCTIONS = ("sin", "cos", "exp", "sqrt")
MAX_LENGTH = 2000

_BINARY = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
           ast.Div: operator.truediv, ast.Pow: operator.pow}
_UNARY = {ast.USub: operator.neg, ast.UAdd: operator.pos}
_SYMBOLS = {ast.BitXor: "^ (use ** for powers)", ast.Mod: "%", ast.FloorDiv: "//", ast.MatMult: "@",
            ast.LShift: "<<", ast.RShift: ">>", ast.BitOr: "|", ast.BitAnd: "&",
            ast.Not: "not", ast.Invert: "~"}

Node = Callable[[Any, Any], Any]   # (t, lib) -> value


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
        return value + 0 * t          # symbolic t (casadi): a constant expression

    def __repr__(self) -> str:
        return f"Expression({self.text!r})"

    def __str__(self) -> str:
        return self.text

    def __eq__(self, other) -> bool:
        return isinstance(other, Expression) and self.text == other.text

    def __hash__(self) -> int:
        return hash(self.text)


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
        if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
            raise SceneError(f"`{key}`: `{name}` takes exactly one argument (in {text!r})")
        a, ta = _compile(node.args[0], key, text)
        return _fold(lambda t, lib: getattr(lib, name)(a(t, lib)), ta, node, key, text)
    what = {ast.Attribute: "attribute access", ast.Subscript: "subscripts",
            ast.Compare: "comparisons", ast.BoolOp: "`and`/`or`", ast.Lambda: "lambda"}
    raise _reject(key, text, what.get(type(node), f"`{type(node).__name__}`"))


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
