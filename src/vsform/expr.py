"""Safe mathematical expressions of time, with exact symbolic derivatives.

User text (scenario files, the command line) is parsed with Python's :mod:`ast` and checked against a
whitelist *before* any sympy object is built: ``sympy.sympify``/``parse_expr`` evaluate arbitrary code
and are never called on user text. Accepted are numbers, the variable ``t``, the constants ``pi`` and
``e``, the operators ``+ - * / **`` (and unary ``+``/``-``), parentheses, and calls of a fixed list of
functions. The checked tree is translated node by node into a sympy expression, differentiated
symbolically and compiled to numpy once.
"""

from __future__ import annotations

import ast
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from vsform.errors import ExpressionError, short_repr

T = sp.Symbol("t", real=True)
"""The time symbol ``t`` used by every expression."""

MAX_LENGTH = 2000
MAX_NODES = 400
MAX_EXPONENT = 64
MAX_CONSTANT = 1e12

_FUNCTIONS: dict[str, tuple[Callable[..., sp.Expr], int]] = {
    "sin": (sp.sin, 1),
    "cos": (sp.cos, 1),
    "tan": (sp.tan, 1),
    "asin": (sp.asin, 1),
    "acos": (sp.acos, 1),
    "atan": (sp.atan, 1),
    "atan2": (sp.atan2, 2),
    "sinh": (sp.sinh, 1),
    "cosh": (sp.cosh, 1),
    "tanh": (sp.tanh, 1),
    "exp": (sp.exp, 1),
    "log": (sp.log, 1),
    "sqrt": (sp.sqrt, 1),
    "abs": (sp.Abs, 1),
}
_CONSTANTS: dict[str, sp.Expr] = {"pi": sp.pi, "e": sp.E}
_BINOPS: dict[type, Callable[[sp.Expr, sp.Expr], sp.Expr]] = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
}

ALLOWED_FUNCTIONS = tuple(sorted(_FUNCTIONS))


def _where(where: str) -> str:
    return f"{where}: " if where else ""


def parse_expression(text: str | float | int, where: str = "") -> sp.Expr:
    """Parse a mathematical expression of ``t`` safely into a sympy expression.

    Parameters
    ----------
    text : str or number
        The expression, e.g. ``"0.1*cos(0.3*t) + 0.025*t - 0.7"``. Numbers are accepted as they are.
    where : str
        Where the text came from (``"file.yaml: reference.x"``), prefixed to error messages.

    Returns
    -------
    sympy.Expr
        The expression in the symbol :data:`T`.

    Raises
    ------
    ExpressionError
        If the text is not a number, ``t``, ``pi``/``e``, an allowed operator or an allowed function
        call; if it is too long or too deeply nested; or if a power has a non-constant or huge exponent.
    """
    if isinstance(text, bool):
        raise ExpressionError(f"{_where(where)}expected a number or an expression in t; got {text!r}")
    if isinstance(text, int | float):
        try:
            finite = math.isfinite(float(text))
        except OverflowError:  # an int beyond float range
            finite = False
        if not finite:
            raise ExpressionError(f"{_where(where)}expected a finite number; got {short_repr(text)}")
        return sp.Float(text) if isinstance(text, float) else sp.Integer(text)
    if not isinstance(text, str):
        raise ExpressionError(
            f"{_where(where)}expected a number or an expression in t; got {type(text).__name__}"
        )
    if len(text) > MAX_LENGTH:
        raise ExpressionError(
            f"{_where(where)}expression too long: {len(text)} characters (at most {MAX_LENGTH})"
        )
    if not text.strip():
        raise ExpressionError(f"{_where(where)}expected an expression in t; got an empty string")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ExpressionError(f"{_where(where)}invalid expression {text!r}: {exc.msg}") from None
    n_nodes = sum(1 for _ in ast.walk(tree))
    if n_nodes > MAX_NODES:
        raise ExpressionError(
            f"{_where(where)}expression too complex: {n_nodes} syntax nodes (at most {MAX_NODES})"
        )
    _check_constants(tree.body, text, where)
    try:
        expr = _Translator(text, where).visit(tree.body)
    except ExpressionError:
        raise
    except (ValueError, TypeError, ArithmeticError) as exc:  # sympy folding constants, e.g. atan(1/sin(pi))
        raise ExpressionError(f"{_where(where)}{short_repr(text)} cannot be evaluated: {exc}") from None
    if expr.has(sp.zoo, sp.oo, -sp.oo, sp.nan, sp.AccumBounds):  # e.g. t/(1 - 1): sympy folds it to zoo
        raise ExpressionError(
            f"{_where(where)}{short_repr(text)} divides by zero or is infinite (sympy reads it as {expr})"
        )
    if expr.has(sp.I):  # e.g. sqrt(-t**2): complex for every t
        raise ExpressionError(f"{_where(where)}{short_repr(text)} is not real-valued (sympy reads it as {expr})")
    return expr


def number_value(value: object, where: str = "") -> float | None:
    """The value of a plain number (int or float) as :class:`TimeFunction` gives it, without sympy; None
    for anything else (text, sympy objects: parse those).

    The same float as ``TimeFunction(value)(0.0)[0]`` and ``float(parse_expression(value).evalf())``,
    bit for bit: a float as it is, an int correctly rounded, and -0.0 as +0.0 (sympy's numbers have no
    signed zero). This is the fast path of constant places and poses: no expression per robot.

    Raises
    ------
    ExpressionError
        For a number that is not finite (the message of :func:`parse_expression`).
    """
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        out = float(value)
    except OverflowError:  # an int beyond float range
        out = math.inf
    if not math.isfinite(out):
        raise ExpressionError(f"{_where(where)}expected a finite number; got {short_repr(value)}")
    return out + 0.0  # -0.0 -> 0.0


_MATH: dict[str, Callable[..., float]] = {
    "sin": math.sin, "cos": math.cos, "tan": math.tan, "asin": math.asin, "acos": math.acos,
    "atan": math.atan, "atan2": math.atan2, "sinh": math.sinh, "cosh": math.cosh, "tanh": math.tanh,
    "exp": math.exp, "log": math.log, "sqrt": math.sqrt, "abs": abs,
}


def _check_constants(node: ast.AST, text: str, where: str) -> float | None:
    """Value (a float) of every constant sub-expression, or None where it depends on t.

    Evaluated in float arithmetic on the already whitelisted tree, *before* sympy builds anything:
    sympy computes exact integer powers (``((9**64)**64)**64`` has millions of digits) and its evalf
    does not return on towers such as ``exp(exp(exp(100)))``. A constant that overflows or is not a real
    number is rejected here.
    """
    def bad(why: str) -> ExpressionError:
        return ExpressionError(f"{_where(where)}a constant part of {text!r} {why}")

    def value(n: ast.AST) -> float | None:
        if isinstance(n, ast.Constant):
            return float(n.value) if isinstance(n.value, int | float) and not isinstance(n.value, bool) else None
        if isinstance(n, ast.Name):
            return {"pi": math.pi, "e": math.e}.get(n.id)
        args: list[float | None]
        if isinstance(n, ast.UnaryOp):
            args = [value(n.operand)]
        elif isinstance(n, ast.BinOp):
            args = [value(n.left), value(n.right)]
        elif isinstance(n, ast.Call):
            args = [value(a) for a in n.args]
        else:
            return None
        if any(a is None for a in args):
            return None
        out: Any
        try:
            if isinstance(n, ast.UnaryOp):
                out = -args[0] if isinstance(n.op, ast.USub) else args[0]  # type: ignore[operator]
            elif isinstance(n, ast.BinOp):
                a, b = args
                ops = {ast.Add: lambda: a + b, ast.Sub: lambda: a - b, ast.Mult: lambda: a * b,  # type: ignore[operator]
                       ast.Div: lambda: a / b, ast.Pow: lambda: a**b}  # type: ignore[operator]
                if type(n.op) not in ops:
                    return None
                out = ops[type(n.op)]()
            else:
                func = _MATH.get(n.func.id) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) else None
                if func is None:
                    return None
                out = func(*args)
        except OverflowError:
            raise bad("is too large") from None
        except ZeroDivisionError:
            raise bad("divides by zero") from None
        except (ValueError, TypeError):
            raise bad("is not a real number") from None
        if isinstance(out, complex):
            raise bad("is not a real number")
        if not math.isfinite(out):
            raise bad("is not finite")
        return float(out)

    return value(node)


@dataclass
class _Translator:
    text: str
    where: str
    depth: int = field(default=0)

    def fail(self, what: str) -> ExpressionError:
        allowed = ", ".join(ALLOWED_FUNCTIONS)
        return ExpressionError(
            f"{_where(self.where)}{what} is not allowed in expression {self.text!r}; "
            f"use numbers, t, pi, e, + - * / ** and the functions {allowed}"
        )

    def visit(self, node: ast.AST) -> sp.Expr:
        self.depth += 1
        try:
            if self.depth > 60:
                raise ExpressionError(f"{_where(self.where)}expression nested too deeply")
            return self._visit(node)
        finally:
            self.depth -= 1

    def _visit(self, node: ast.AST) -> sp.Expr:
        if isinstance(node, ast.Constant):
            value = node.value
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise self.fail(f"the constant {value!r}")
            if abs(value) > MAX_CONSTANT:
                raise ExpressionError(
                    f"{_where(self.where)}number {value!r} too large (at most {MAX_CONSTANT:g})"
                )
            return sp.Integer(value) if isinstance(value, int) else sp.Float(value)
        if isinstance(node, ast.Name):
            if node.id == "t":
                return T
            if node.id in _CONSTANTS:
                return _CONSTANTS[node.id]
            raise self.fail(f"the name {node.id!r} (only t, pi and e are known)")
        if isinstance(node, ast.UnaryOp):
            operand = self.visit(node.operand)
            if isinstance(node.op, ast.USub):
                return -operand
            if isinstance(node.op, ast.UAdd):
                return operand
            raise self.fail(f"the operator {type(node.op).__name__}")
        if isinstance(node, ast.BinOp):
            op = _BINOPS.get(type(node.op))
            if op is None:
                raise self.fail(f"the operator {type(node.op).__name__}")
            left = self.visit(node.left)
            right = self.visit(node.right)
            if isinstance(node.op, ast.Pow):
                self._check_exponent(right)
            return op(left, right)
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name):
                raise self.fail("calling anything but a plain function name")
            name = node.func.id
            if name not in _FUNCTIONS:
                raise self.fail(f"the function {name!r}")
            if node.keywords:
                raise self.fail("a keyword argument")
            func, n_args = _FUNCTIONS[name]
            if len(node.args) != n_args:
                raise ExpressionError(
                    f"{_where(self.where)}{name}() takes {n_args} argument(s); got {len(node.args)} "
                    f"in {self.text!r}"
                )
            return func(*(self.visit(a) for a in node.args))
        kind = {
            ast.Attribute: "attribute access",
            ast.Lambda: "a lambda",
            ast.ListComp: "a comprehension",
            ast.GeneratorExp: "a comprehension",
            ast.SetComp: "a comprehension",
            ast.DictComp: "a comprehension",
            ast.Subscript: "subscripting",
            ast.Compare: "a comparison",
            ast.BoolOp: "a boolean operator",
            ast.IfExp: "a conditional expression",
            ast.JoinedStr: "a string",
            ast.NamedExpr: "an assignment",
        }.get(type(node), f"the syntax {type(node).__name__}")
        raise self.fail(kind)

    def _check_exponent(self, exponent: sp.Expr) -> None:
        if exponent.free_symbols:
            raise ExpressionError(
                f"{_where(self.where)}exponents must be constants (use exp() for t in an exponent) "
                f"in {self.text!r}"
            )
        value = complex(exponent.evalf())
        if abs(value) > MAX_EXPONENT:
            raise ExpressionError(
                f"{_where(self.where)}exponent {exponent} too large (at most {MAX_EXPONENT}) in {self.text!r}"
            )


class TimeFunction:
    """A scalar function of time with exact derivatives, compiled to numpy once.

    Parameters
    ----------
    expr : sympy.Expr or str or float
        Expression in :data:`T`; text goes through :func:`parse_expression`.
    order : int
        Highest derivative needed (default 3: the dynamic law needs third derivatives of positions).
    where : str
        Origin of the text, for error messages.

    Notes
    -----
    ``self(t)`` returns an array of shape ``(order + 1,) + t.shape``: the value and the derivatives
    d^k f / dt^k for k = 1..order, obtained by ``sympy.diff`` (never finite differences). At the kinks of
    ``abs`` (and jumps of its derivative ``sign``) the derivatives are those almost everywhere: the
    Dirac impulses of the distributional derivative are dropped.
    """

    def __init__(self, expr: sp.Expr | str | float, order: int = 3, where: str = "") -> None:
        self.expr: sp.Expr = expr if isinstance(expr, sp.Basic) else parse_expression(expr, where)
        self.order = order
        derivs = [self.expr]
        if self.expr.is_Number:  # what sympy.diff gives a number (its zero), without asking it
            derivs += [sp.S.Zero] * order
        else:
            for _ in range(order):
                # abs and sign differentiate to DiracDelta at their kinks: the derivative almost everywhere
                # (the impulse dropped) is what numpy evaluates and what a solver stepping over a kink sees.
                derivs.append(sp.diff(derivs[-1], T).replace(sp.DiracDelta, lambda *args: sp.S.Zero))
        if any(d.has(sp.Derivative, sp.Subs) for d in derivs):
            pre = f"{where}: " if where else ""
            raise ExpressionError(
                f"{pre}{self.expr} cannot be differentiated in closed form (is it real-valued for real t? "
                "e.g. acos and asin need arguments in [-1, 1])"
            )
        self.derivatives: tuple[sp.Expr, ...] = tuple(derivs)
        self.is_constant = not self.expr.free_symbols
        if self.is_constant:
            try:
                self._const = np.array([float(d) for d in derivs])
            except TypeError:  # e.g. a complex constant such as acos(2)
                pre = f"{where}: " if where else ""
                raise ExpressionError(f"{pre}expected a real number; got {self.expr}") from None
            return  # a constant is its table of values: nothing to compile
        self._f = sp.lambdify(T, derivs, modules="numpy", cse=True)

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        t_arr = np.asarray(t, dtype=float)
        if self.is_constant:
            return np.broadcast_to(
                self._const.reshape((-1,) + (1,) * t_arr.ndim), (self.order + 1, *t_arr.shape)
            ).copy()
        with np.errstate(all="ignore"):
            vals = self._f(t_arr)
        return np.stack([np.broadcast_to(np.asarray(v, dtype=float), t_arr.shape) for v in vals])

    def __repr__(self) -> str:
        return f"TimeFunction({str(self.expr)!r})"


#: Expressions with more operations than this skip the symbolic domain analysis (sympy's
#: ``continuous_domain`` can be slow on large trees); the numeric check still runs.
MAX_DOMAIN_OPS = 200

_ENTIRE = (sp.sin, sp.cos, sp.exp, sp.sinh, sp.cosh, sp.tanh, sp.atan, sp.Abs)


def _polynomial_degree(a: sp.Expr, max_degree: int) -> bool:
    return bool(a.is_polynomial(T)) and sp.degree(a, T) <= max_degree


def _tame(a: sp.Expr, max_degree: int, functions: bool = True) -> bool:
    """An argument whose zeros sympy finds quickly: a polynomial in t of low degree, or (``functions``)
    a polynomial of degree <= 2 in one entire function f (sin, cos, exp, ...) of a linear argument."""
    if not a.free_symbols or _polynomial_degree(a, max_degree):
        return True
    if not functions:
        return False
    atoms = a.atoms(sp.Function)
    if len(atoms) != 1:
        return False
    (f,) = atoms
    if not (isinstance(f, _ENTIRE) and _polynomial_degree(f.args[0], 1)):
        return False
    u = sp.Dummy("u")
    rest = a.subs(f, u)
    if rest.free_symbols - {u}:
        return False
    return bool(rest.is_polynomial(u)) and sp.degree(rest, u) <= 2


def _domain_is_tractable(expr: sp.Expr) -> bool:
    """Whether sympy's ``continuous_domain`` can be asked about ``expr`` without risk of running for
    minutes (it solves for the poles: tan(sinh(t)) has infinitely many, found by no closed form). Every
    possible source of a singularity -- a power that is not a positive integer, log, tan, asin, acos --
    must have a :func:`_tame` argument (periodic tan: of degree 1)."""
    for node in sp.preorder_traversal(expr):
        if isinstance(node, sp.Pow) and node.base.free_symbols and not (node.exp.is_Integer and node.exp > 0):
            # a pole (solve base = 0) or a root (solve base >= 0: an inequality, slower)
            if not (_tame(node.base, 6) if node.exp.is_Integer else _tame(node.base, 2, functions=False)):
                return False
        elif isinstance(node, sp.tan):
            if not _tame(node.args[0], 1, functions=False):
                return False
        elif isinstance(node, sp.log | sp.asin | sp.acos):  # inequalities
            if not _tame(node.args[0], 2, functions=False):
                return False
        elif isinstance(node, sp.Function) and not isinstance(node, _ENTIRE):
            return False  # atan2 and anything else: continuous_domain does not know them
    return True


@functools.lru_cache(maxsize=1024)
def first_undefined_time(text: str | float, t_end: float, order: int = 3, n_samples: int = 4001) -> float | None:
    """The first time in [0, t_end] where an expression of t, or one of its derivatives up to ``order``,
    is not defined or not finite; None when it is finite over the whole interval.

    Two checks: sympy's ``continuous_domain`` of the expression itself on [0, t_end] (poles such as
    1/(3 - t) or tan(t), logarithms and roots of negative numbers), then the value and the exact
    derivatives on ``n_samples`` points (what numpy will compute: e.g. (t - 3)**(1/3) is NaN for t < 3,
    sqrt(t) has an infinite slope at 0). Cached: sweeps validate the same expressions many times.
    """
    expr = parse_expression(text)
    if not expr.free_symbols:
        return None
    span = sp.Interval(0, sp.Float(t_end))
    if sp.count_ops(expr) <= MAX_DOMAIN_OPS and _domain_is_tractable(expr):
        try:
            from sympy.calculus.util import continuous_domain

            outside = span - continuous_domain(expr, T, span)
            if outside is not sp.S.EmptySet:
                return float(outside.inf)
        except Exception:  # sympy gives up in many ways (NotImplementedError, TypeError, ...)
            pass  # undecided symbolically: the numeric check below decides
    grid = np.linspace(0.0, float(t_end), n_samples)
    values = TimeFunction(expr, order=order)(grid)
    finite = np.all(np.isfinite(values), axis=0)
    return None if finite.all() else float(grid[int(np.argmin(finite))])
