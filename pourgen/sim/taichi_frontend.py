"""Taichi's kernel frontend, made cheaper without changing what it builds.

While Taichi 1.7 turns a kernel's Python AST into its IR, it formats a source-position
message for every node it visits (file, line, the source line and a caret under the node,
each wrapped at 80 columns by ``textwrap``), including every copy of a node that a
``ti.static`` loop unrolls. The solver's kernels unroll the 19 lattice directions, so
building them formats about 200,000 such messages, and that formatting is most of what a
process spends before its first step (``bench/bench_frontend.py``). A message depends only
on where the node sits in the source, so it is memoised here: the IR, the offline cache
keys and every error message stay exactly as Taichi makes them.
"""

from __future__ import annotations

from taichi.lang.ast import ast_transformer_utils

_Context = ast_transformer_utils.ASTTransformerContext
_FORMAT = _Context.get_pos_info
_MEMO: dict[tuple, str] = {}


def _position_key(ctx, node) -> tuple:
    """Everything Taichi's message reads: the function's place and the node's extent."""
    body = getattr(node, "body", None)
    first_body_line = body[0].lineno if isinstance(body, list) and body else None
    return (ctx.file, ctx.lineno_offset, ctx.indent, ctx.func.func.__name__, type(node).__name__,
            node.lineno, node.end_lineno, node.col_offset, node.end_col_offset, first_body_line)


def _memoised_pos_info(ctx, node) -> str:
    key = _position_key(ctx, node)
    msg = _MEMO.get(key)
    if msg is None:
        msg = _MEMO[key] = _FORMAT(ctx, node)
    return msg


def install() -> None:
    """Memoise Taichi's position messages in this process (idempotent)."""
    _Context.get_pos_info = _memoised_pos_info
