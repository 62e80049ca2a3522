"""A safe parser for user constraint expressions: text in, CasADi expression out, no Python evaluated.

The text is parsed by Python's `ast` module (``mode="eval"``) and only a whitelist of node types is accepted:
numbers, names from a given set, ``+ - * / ** ^`` (``^`` means power), unary ``+ -``, parentheses and calls of the
functions in `FUNCTIONS`. Anything else (attributes, subscripts, comparisons, keywords, strings, lambdas...) is
rejected with a message naming the offending piece. The tree is then walked to build the CasADi expression; nothing
is ever passed to `eval`.
"""

from __future__ import annotations

import ast
import difflib
import math
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field

import casadi as ca

from ..errors import ParameterError

MAX_LENGTH = 2000
"""Characters; longer expressions are refused (a constraint is a formula, not a program)."""

FUNCTIONS: dict[str, tuple[int, Callable[..., ca.SX]]] = {
    "sin": (1, ca.sin),
    "cos": (1, ca.cos),
    "tan": (1, ca.tan),
    "asin": (1, ca.asin),
    "acos": (1, ca.acos),
    "atan": (1, ca.atan),
    "atan2": (2, ca.atan2),
    "sinh": (1, ca.sinh),
    "cosh": (1, ca.cosh),
    "tanh": (1, ca.tanh),
    "sqrt": (1, ca.sqrt),
    "exp": (1, ca.exp),
    "log": (1, ca.log),
    "abs": (1, ca.fabs),
    "hypot": (2, ca.hypot),
    "min": (2, ca.fmin),
    "max": (2, ca.fmax),
}
"""name -> (number of arguments, CasADi function)."""

CONSTANTS = {"pi": math.pi}

_BINARY = {
    ast.Add: lambda a, b: a + b,
    ast.Sub: lambda a, b: a - b,
    ast.Mult: lambda a, b: a * b,
    ast.Div: lambda a, b: a / b,
    ast.Pow: lambda a, b: a**b,
}
_UNARY = {ast.USub: lambda a: -a, ast.UAdd: lambda a: a}


@dataclass(frozen=True)
class Expression:
    """A parsed, checked expression. `names` are the variables it uses; `build(env)` gives the CasADi value.

    Two expressions of the same text are equal, so equal configs give equal model structures (one model, one
    compiled library)."""

    text: str
    tree: ast.expr = field(compare=False)  # follows from text; ast nodes compare by identity
    names: frozenset[str] = frozenset()

    def build(self, env: Mapping[str, ca.SX]) -> ca.SX:
        return _build(self.tree, env)


def _describe(node: ast.AST, source: str) -> str:
    segment = ast.get_source_segment(source, node)
    return f"'{_short(segment)}'" if segment else type(node).__name__


def _short(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _suggest(word: str, choices: Collection[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def parse(text: str, names: Collection[str]) -> Expression:
    """Parse `text` allowing the variables `names`, the constants in `CONSTANTS` and the functions in `FUNCTIONS`.

    Raises ParameterError with a one-line reason on anything else.
    """
    if not isinstance(text, str):
        raise ParameterError(f"must be a string, got {type(text).__name__}")
    if not text.strip():
        raise ParameterError("the expression is empty")
    if len(text) > MAX_LENGTH:
        raise ParameterError(f"the expression is {len(text)} characters long; the limit is {MAX_LENGTH}")
    source = text.replace("^", "**")
    try:
        tree = ast.parse(source.strip(), mode="eval").body
    except SyntaxError as exc:
        where = f" at column {exc.offset}" if exc.offset else ""
        raise ParameterError(f"cannot parse '{_short(text)}': {exc.msg}{where}") from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise ParameterError(f"cannot parse '{_short(text)}': {type(exc).__name__}") from None
    used: set[str] = set()
    allowed = set(names) | set(CONSTANTS)
    try:
        _check(tree, source.strip(), allowed, used)
    except RecursionError:
        raise ParameterError(f"cannot parse '{_short(text)}': nested too deeply") from None
    return Expression(text, tree, frozenset(used))


def _check(node: ast.AST, source: str, allowed: set[str], used: set[str]) -> None:
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, int | float):
            raise ParameterError(f"{_describe(node, source)} is not a number")
        try:
            value = float(node.value)
        except OverflowError:
            raise ParameterError(f"the number {_describe(node, source)} is too large") from None
        if not math.isfinite(value):
            raise ParameterError(f"the number {_describe(node, source)} is not finite")
    elif isinstance(node, ast.Name):
        if node.id in FUNCTIONS:
            raise ParameterError(f"'{node.id}' is a function: write {node.id}(...)")
        if node.id not in allowed:
            raise ParameterError(f"unknown name '{node.id}'{_suggest(node.id, allowed)}; "
                                 f"allowed: {', '.join(sorted(allowed))}")
        if node.id not in CONSTANTS:
            used.add(node.id)
    elif isinstance(node, ast.BinOp):
        if type(node.op) not in _BINARY:
            raise ParameterError(f"operator in {_describe(node, source)} is not allowed; use + - * / ^ **")
        _check(node.left, source, allowed, used)
        _check(node.right, source, allowed, used)
    elif isinstance(node, ast.UnaryOp):
        if type(node.op) not in _UNARY:
            raise ParameterError(f"operator in {_describe(node, source)} is not allowed; use + - * / ^ **")
        _check(node.operand, source, allowed, used)
    elif isinstance(node, ast.Call):
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            name = node.func.id if isinstance(node.func, ast.Name) else ast.get_source_segment(source, node.func)
            raise ParameterError(f"unknown function '{name}'{_suggest(str(name), FUNCTIONS)}; "
                                 f"allowed: {', '.join(FUNCTIONS)}")
        arity = FUNCTIONS[node.func.id][0]
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            raise ParameterError(f"{_describe(node, source)}: give the arguments of {node.func.id} by position")
        if len(node.args) != arity:
            raise ParameterError(f"{node.func.id} takes {arity} argument{'s' if arity > 1 else ''}, "
                                 f"got {len(node.args)} in {_describe(node, source)}")
        for arg in node.args:
            _check(arg, source, allowed, used)
    else:
        raise ParameterError(f"{_describe(node, source)} is not allowed in an expression "
                             "(numbers, names, + - * / ^, parentheses and function calls only)")


def _build(node: ast.expr, env: Mapping[str, ca.SX]) -> ca.SX:
    # numbers become SX constants, so 1/0 or (-1)^0.5 give inf/NaN expressions instead of Python exceptions
    if isinstance(node, ast.Constant):
        return ca.SX(float(node.value))
    if isinstance(node, ast.Name):
        return ca.SX(CONSTANTS[node.id]) if node.id in CONSTANTS else env[node.id]
    if isinstance(node, ast.BinOp):
        return _BINARY[type(node.op)](_build(node.left, env), _build(node.right, env))
    if isinstance(node, ast.UnaryOp):
        return _UNARY[type(node.op)](_build(node.operand, env))
    assert isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
    return FUNCTIONS[node.func.id][1](*[_build(a, env) for a in node.args])
