"""Safe parsing of level-set equations into sympy expressions.

Users may type their own surface (``--equation "cos(X)+cos(Y)+cos(Z)"``). The text is
parsed with :mod:`ast` and only a whitelist of nodes is turned into a sympy expression,
so no user text is ever evaluated as Python. sympy then gives exact gradients and
Hessians, and ``lambdify`` turns them into vectorised numpy functions.

sympy computes numbers exactly, so ``9**9**9`` or ``2**-99999999`` would run for hours and
2000 nested minus signs overflow the stack: exponents, literals and nesting are bounded
here, before sympy sees them (an equation may come from a file's header, not only a user).
"""

from __future__ import annotations

import ast
import math

import sympy as sp

from ..errors import InputError

X, Y, Z = sp.symbols("X Y Z", real=True)
PHASE_SYMBOLS = (X, Y, Z)

_FUNCTIONS = {
    "sin": sp.sin,
    "cos": sp.cos,
    "tan": sp.tan,
    "exp": sp.exp,
    "sqrt": sp.sqrt,
    "abs": sp.Abs,
    "sinh": sp.sinh,
    "cosh": sp.cosh,
    "tanh": sp.tanh,
}
_NAMES = {
    "X": X, "Y": Y, "Z": Z,
    # lower case is accepted as the same phase variable (X = 2*pi*x/L)
    "x": X, "y": Y, "z": Z,
    "pi": sp.pi,
}
_BINARY = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
}
_MAX_LENGTH = 2000
MAX_EXPONENT = 100  # |numeric exponent|; cos(X)**1000000 is not a surface anyone means
MAX_LITERAL = 1e6  # |a number in the text|
MAX_DEPTH = 50  # nesting of operations and calls


def parse_equation(text: str) -> sp.Expr:
    """Parse an equation in X, Y, Z (phases, X = 2*pi*x/L) into a sympy expression.

    Raises InputError with a one-line reason for anything outside the whitelist.
    """
    if not isinstance(text, str):
        raise InputError(f"equation must be a string such as 'cos(X)+cos(Y)+cos(Z)', got {text!r}", param="equation")
    if not text.strip():
        raise InputError("equation is empty; give an expression in X, Y, Z such as 'cos(X)+cos(Y)+cos(Z)'",
                         param="equation")
    if len(text) > _MAX_LENGTH:
        raise InputError(f"equation is longer than {_MAX_LENGTH} characters", param="equation")
    try:
        # "cos(X)^2" as most people write it; Python's ^ would bind looser than +
        tree = ast.parse(text.strip().replace("^", "**"), mode="eval")
    except SyntaxError as exc:
        raise InputError(f"equation is not a valid expression: {exc.msg} at column {exc.offset}",
                         param="equation") from None
    except (RecursionError, MemoryError, ValueError):
        raise InputError(f"equation is nested too deeply (at most {MAX_DEPTH} levels)", param="equation") from None
    expr = _convert(tree.body, 0)
    if expr.has(sp.zoo, sp.oo, -sp.oo, sp.nan):
        raise InputError("equation divides by zero (or is infinite)", param="equation")
    if expr.has(sp.I):
        raise InputError("equation is not real (a root or power of a negative number)", param="equation")
    if not expr.free_symbols & set(PHASE_SYMBOLS):
        raise InputError("equation must use at least one of X, Y, Z", param="equation")
    return expr


def _bad(text: str) -> InputError:
    return InputError(f"equation: {text}", param="equation")


def _power(base: sp.Expr, exponent: sp.Expr) -> sp.Expr:
    """base**exponent, refused when a numeric exponent is large (sympy would compute it exactly)."""
    if not exponent.free_symbols:
        value = complex(exponent.evalf(15))
        if abs(value) > MAX_EXPONENT:
            raise _bad(f"exponent {exponent} is too large (at most {MAX_EXPONENT} in size)")
        if not base.free_symbols:
            size = abs(complex(base.evalf(15)))
            if size > 0 and abs(value) * abs(math.log10(size)) > 300:
                raise _bad(f"a power {size:.3g}**{value.real:g} is too large a number")
    elif not base.free_symbols and abs(complex(base.evalf(15))) > MAX_LITERAL:
        raise _bad(f"base {base} of a variable power is too large")
    return base**exponent


def _convert(node: ast.AST, depth: int) -> sp.Expr:
    if depth > MAX_DEPTH:
        raise _bad(f"nested too deeply (at most {MAX_DEPTH} levels)")
    depth += 1
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        if abs(node.value) > MAX_LITERAL:
            raise _bad(f"the number {node.value:g} is too large (at most {MAX_LITERAL:g})")
        return sp.Float(node.value) if isinstance(node.value, float) else sp.Integer(node.value)
    if isinstance(node, ast.Name):
        if node.id in _NAMES:
            return _NAMES[node.id]
        raise _bad(f"unknown name '{node.id}' (allowed: X, Y, Z, pi and {', '.join(sorted(_FUNCTIONS))})")
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        left, right = _convert(node.left, depth), _convert(node.right, depth)
        if isinstance(node.op, ast.Pow):
            return _power(left, right)
        return _BINARY[type(node.op)](left, right)
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        operand = _convert(node.operand, depth)
        return -operand if isinstance(node.op, ast.USub) else operand
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
        if node.func.id not in _FUNCTIONS:
            raise _bad(f"unknown function '{node.func.id}' (allowed: {', '.join(sorted(_FUNCTIONS))})")
        if node.keywords or len(node.args) != 1:
            raise _bad(f"{node.func.id}() takes exactly one argument")
        return _FUNCTIONS[node.func.id](_convert(node.args[0], depth))
    raise _bad(f"'{ast.unparse(node)}' is not allowed (use numbers, X, Y, Z, + - * / ^ and functions)")
