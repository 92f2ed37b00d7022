"""Safe parsing of level-set equations into sympy expressions.

Users may type their own surface (``--equation "cos(X)+cos(Y)+cos(Z)"``). The text is
parsed with :mod:`ast` and only a whitelist of nodes is turned into a sympy expression,
so no user text is ever evaluated as Python. sympy then gives exact gradients and
Hessians, and ``lambdify`` turns them into vectorised numpy functions.
"""

from __future__ import annotations

import ast

import sympy as sp

from .errors import InputError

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


def parse_equation(text: str) -> sp.Expr:
    """Parse an equation in X, Y, Z (phases, X = 2*pi*x/L) into a sympy expression.

    Raises InputError with a one-line reason for anything outside the whitelist.
    """
    if not isinstance(text, str) or not text.strip():
        raise InputError("--equation is empty; give an expression in X, Y, Z such as 'cos(X)+cos(Y)+cos(Z)'")
    if len(text) > _MAX_LENGTH:
        raise InputError(f"--equation is longer than {_MAX_LENGTH} characters")
    try:
        # "cos(X)^2" as most people write it; Python's ^ would bind looser than +
        tree = ast.parse(text.strip().replace("^", "**"), mode="eval")
    except SyntaxError as exc:
        raise InputError(f"--equation is not a valid expression: {exc.msg} at column {exc.offset}") from None
    expr = _convert(tree.body)
    if not expr.free_symbols & set(PHASE_SYMBOLS):
        raise InputError("--equation must use at least one of X, Y, Z")
    return expr


def _convert(node: ast.AST) -> sp.Expr:
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
        return sp.Float(node.value) if isinstance(node.value, float) else sp.Integer(node.value)
    if isinstance(node, ast.Name):
        if node.id in _NAMES:
            return _NAMES[node.id]
        raise InputError(f"--equation: unknown name '{node.id}' (allowed: X, Y, Z, pi and {', '.join(sorted(_FUNCTIONS))})")
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        return _BINARY[type(node.op)](_convert(node.left), _convert(node.right))
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        operand = _convert(node.operand)
        return -operand if isinstance(node.op, ast.USub) else operand
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
        if node.func.id not in _FUNCTIONS:
            raise InputError(f"--equation: unknown function '{node.func.id}' (allowed: {', '.join(sorted(_FUNCTIONS))})")
        if node.keywords or len(node.args) != 1:
            raise InputError(f"--equation: {node.func.id}() takes exactly one argument")
        return _FUNCTIONS[node.func.id](_convert(node.args[0]))
    raise InputError(f"--equation: '{ast.unparse(node)}' is not allowed (use numbers, X, Y, Z, + - * / ^ and functions)")
