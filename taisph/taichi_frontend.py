"""Shorter start-up: Taichi's front end with its source-position strings computed once per position.

Every process compiles its kernels again from the Python source: Taichi 1.7's offline cache keys a
kernel by the intermediate representation that its front end (Python AST → CHI IR) produces, so the
front end runs at every start, and each ``ti.func`` is transformed again at every call site it is
inlined into.  For every AST node the front end formats a position string (file, line, the source
line and a caret line under the node, both wrapped at 80 columns by ``textwrap``) and pushes it as the
node's debug information, whether or not an error is ever reported.  In a start of
``scenarios/wet_planetesimals.toml`` that is ~143,000 strings for ~120,000 nodes, and the wrapping is
about half of the front end's time.

:func:`install` replaces ``ASTTransformerContext.get_pos_info`` by :func:`_get_pos_info`, which returns
the string the original formats, from a table keyed by everything the string depends on: the file, the
function's name, its first line and indentation, the node's class and span, and the source lines the
string quotes.  The strings are the same characters (tests/test_taichi_frontend.py compares them for
every node of every taisph kernel), so the IR, the offline cache's keys and every error message are
unchanged.  Measured (benchmarks/README.md, "start-up"): the first three steps of the scenario, start
to finish, 9.5 → 7.1 s on 2 threads.
"""

from __future__ import annotations

from taichi.lang.ast import ast_transformer_utils as _utils

_ORIGINAL = _utils.ASTTransformerContext.get_pos_info
_MULTILINE_HEADS = ("For", "While", "FunctionDef", "If")   # nodes whose string quotes their head only
_MAX_ENTRIES = 500_000       # a bound on the table (~100 MB at most); cleared when reached
_table: dict = {}


def _get_pos_info(self, node) -> str:
    """``ASTTransformerContext.get_pos_info`` looked up by what determines it (see the module docstring)."""
    first = node.lineno - 1
    last = node.end_lineno
    if last != node.lineno and node.__class__.__name__ in _MULTILINE_HEADS:
        last = max(node.body[0].lineno - 1, node.lineno)
    key = (self.file, self.func.func.__name__, self.lineno_offset, self.indent, node.__class__,
           node.lineno, node.end_lineno, node.col_offset, node.end_col_offset, tuple(self.src[first:last]))
    info = _table.get(key)
    if info is None:
        if len(_table) >= _MAX_ENTRIES:
            _table.clear()
        info = _table[key] = _ORIGINAL(self, node)
    return info


def install() -> None:
    """Use the memoised position strings from now on (idempotent)."""
    _utils.ASTTransformerContext.get_pos_info = _get_pos_info


def uninstall() -> None:
    """Back to Taichi's own ``get_pos_info`` (for tests)."""
    _utils.ASTTransformerContext.get_pos_info = _ORIGINAL
