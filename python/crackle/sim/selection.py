"""Vertex selections for ``[[fixed]]`` (fixed boundaries, thesis §4.1).

A selection is ``where = "boundary"`` (every vertex on the surface's outline), or a small
expression over the vertex coordinates ``x, y, z`` in input units, such as ``"z < 0.02"`` or
``"boundary and z < 0.1"``. Expressions are parsed, not ``eval``-ed: only names, numbers,
arithmetic, comparisons, ``and``/``or``/``not`` and ``abs sqrt hypot min max`` are allowed.
"""

from __future__ import annotations

import ast
from typing import Any, Mapping, Sequence

import numpy as np

from crackle.base.errors import ParamError
from crackle.mesh.meshes import boundary_vertices

_FUNCS = {"abs": np.abs, "sqrt": np.sqrt, "hypot": np.hypot, "min": np.minimum, "max": np.maximum}
_BIN = {ast.Add: np.add, ast.Sub: np.subtract, ast.Mult: np.multiply, ast.Div: np.divide, ast.Pow: np.power}
_CMP = {ast.Lt: np.less, ast.LtE: np.less_equal, ast.Gt: np.greater, ast.GtE: np.greater_equal,
        ast.Eq: np.equal, ast.NotEq: np.not_equal}


def evaluate(expr: str, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The boolean per-vertex mask an expression selects."""
    v = np.asarray(vertices, dtype=np.float64)
    names = {"x": v[:, 0], "y": v[:, 1], "z": v[:, 2]}
    if "boundary" in expr:
        names["boundary"] = boundary_vertices(faces, len(v))
    return _evaluate(expr, names, len(v), "fixed selection", "x, y, z or boundary",
                     "\"boundary\" or \"z < 0.02\"")


def evaluate_points(expr: str, points: np.ndarray, extra: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
    """The boolean mask an expression selects among points (face centroids for the regions of
    ``[[stress]] where = ...``): names x, y, z, plus ``extra`` per-point arrays."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    names = {"x": p[:, 0], "y": p[:, 1], "z": p[:, 2], **dict(extra or {})}
    return _evaluate(expr, names, len(p), "region", ", ".join(names), "\"x > 0\" or \"dark > 0.5\"")


def _evaluate(expr: str, names: Mapping[str, Any], count: int, label: str, known: str, example: str) -> np.ndarray:
    try:
        tree = ast.parse(expr.strip(), mode="eval")
    except SyntaxError as e:
        raise ParamError(f"{label} {expr!r} is not a valid expression ({e.msg}); "
                           f"write e.g. {example}") from None

    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name):
            if node.id not in names:
                raise ParamError(f"{label} {expr!r}: unknown name {node.id!r} (use {known})")
            return names[node.id]
        if isinstance(node, ast.BinOp) and type(node.op) in _BIN:
            return _BIN[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -ev(node.operand)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            return np.logical_not(ev(node.operand))
        if isinstance(node, ast.BoolOp):
            vals = [ev(x) for x in node.values]
            op = np.logical_and if isinstance(node.op, ast.And) else np.logical_or
            out = vals[0]
            for x in vals[1:]:
                out = op(out, x)
            return out
        if isinstance(node, ast.Compare):
            left = ev(node.left)
            out = np.ones(count, dtype=bool)
            for op, right in zip(node.ops, node.comparators):
                if type(op) not in _CMP:
                    break
                r = ev(right)
                out = out & _CMP[type(op)](left, r)
                left = r
            else:
                return out
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in _FUNCS and not node.keywords:
            return _FUNCS[node.func.id](*[ev(a) for a in node.args])
        raise ParamError(f"{label} {expr!r}: {ast.unparse(node)!r} is not allowed "
                           f"(only {known}, numbers, + - * / **, comparisons, and/or/not, "
                           "abs sqrt hypot min max)")

    out = np.broadcast_to(np.asarray(ev(tree), dtype=bool), (count,))
    return np.array(out, dtype=bool)


def fixed_mask(selections: Sequence[Mapping[str, Any]] | None, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray | None:
    """The union of the ``[[fixed]]`` selections, or None when there are none."""
    if not selections:
        return None
    mask = np.zeros(len(vertices), dtype=bool)
    for i, sel in enumerate(selections):
        if not isinstance(sel, Mapping) or set(sel) - {"where"} or "where" not in sel:
            raise ParamError(f"fixed.{i} must be a table with one key, where = \"...\" "
                               f"(got {dict(sel) if isinstance(sel, Mapping) else sel!r})")
        if not isinstance(sel["where"], str):
            raise ParamError(f"fixed.{i}.where must be a string such as \"boundary\" or \"z < 0.02\"")
        mask |= evaluate(sel["where"], vertices, faces)
    return mask
