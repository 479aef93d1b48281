"""The memoised position strings of :mod:`taisph.taichi_frontend` are the strings Taichi formats.

For every statement and expression node of every ``ti.kernel`` / ``ti.func`` in taisph's own source
(parsed as Taichi parses a function: its source lines dedented, the indentation kept in the context),
the memoised string equals the original one — looked up a first and a second time, and for the same
node seen from a context at another line offset, indentation, file or function name (what the table
must tell apart).  Then the error message of a kernel that does not compile is the same with and
without it.
"""

import ast
import inspect
import pathlib
import textwrap

import pytest
import taichi as ti

import taisph
import taisph.taichi_frontend as frontend


class _Func:
    def __init__(self, name):
        self.func = type("f", (), {"__name__": name})


class _Context:
    """The attributes of ``ASTTransformerContext`` that ``get_pos_info`` reads."""

    def __init__(self, file, name, src, start_lineno):
        self.file = file
        self.func = _Func(name)
        self.src = src
        self.lineno_offset = start_lineno - 1
        self.indent = len(src[0]) - len(src[0].lstrip(" "))


def _taichi_functions():
    """(file, name, source lines, first line) of every ti.kernel / ti.func definition in taisph."""
    root = pathlib.Path(taisph.__file__).parent
    found = []
    for path in sorted(root.rglob("*.py")):
        text = path.read_text()
        lines = text.splitlines()
        for node in ast.walk(ast.parse(text)):
            if not isinstance(node, ast.FunctionDef):
                continue
            names = [ast.unparse(d) for d in node.decorator_list]
            if not any(n.startswith(("ti.kernel", "ti.func")) for n in names):
                continue
            first = node.decorator_list[0].lineno
            found.append((str(path), node.name, lines[first - 1:node.end_lineno], first))
    return found


FUNCTIONS = _taichi_functions()


def test_taisph_has_kernels_to_check():
    assert len(FUNCTIONS) > 100      # the test below sees the real kernels, not an empty list


@pytest.mark.parametrize("chunk", range(4))
def test_same_string_for_every_node_of_every_taisph_kernel(chunk):
    frontend._table.clear()
    nodes_checked = 0
    for file, name, src, start in FUNCTIONS[chunk::4]:
        tree = ast.parse(textwrap.dedent("\n".join(src)))
        contexts = [_Context(file, name, src, start), _Context(file, name, src, start + 7),
                    _Context(file + "x", name, src, start), _Context(file, name + "_", src, start),
                    _Context(file, name, ["    " + s for s in src], start), _Context(file, name, src, start)]
        contexts[-1].indent += 2     # the indentation alone (Taichi derives it from the first line)
        for node in ast.walk(tree):
            if not isinstance(node, (ast.stmt, ast.expr)):
                continue
            for ctx in contexts:
                expected = frontend._ORIGINAL(ctx, node)
                assert frontend._get_pos_info(ctx, node) == expected       # formatted and stored
                assert frontend._get_pos_info(ctx, node) == expected       # looked up
            nodes_checked += 1
    assert nodes_checked > 1000


def test_different_source_lines_are_not_confused():
    """Two functions with the same name, file and first line but different text (an edited file)."""
    frontend._table.clear()
    a = ["@ti.func", "def f(x):", "    return x + 1.0"]
    b = ["@ti.func", "def f(x):", "    return x * 2.0 + 1.0 + x * x"]
    for src in (a, b, a):
        ctx = _Context("m.py", "f", src, 10)
        for node in ast.walk(ast.parse("\n".join(src))):
            if isinstance(node, (ast.stmt, ast.expr)):
                assert frontend._get_pos_info(ctx, node) == frontend._ORIGINAL(ctx, node)


def _bad_kernel():
    @ti.kernel
    def broken(a: ti.types.ndarray(), n: ti.i32):
        for i in range(n):
            a[i] = a[i] + an_undefined_name_with_a_long_line_to_wrap_beyond_eighty_columns * 2.0 + a[i] * a[i]  # noqa: F821 (the error under test)

    return broken


def test_compile_error_message_unchanged():
    arr = ti.ndarray(float, shape=(4,))
    messages = []
    for use in (frontend.uninstall, frontend.install):
        use()
        with pytest.raises(ti.TaichiCompilationError) as err:
            _bad_kernel()(arr, 4)
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    assert "an_undefined_name" in messages[1] and inspect.getsourcefile(_bad_kernel) in messages[1]
