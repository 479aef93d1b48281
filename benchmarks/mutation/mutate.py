"""Mutation testing of taisph's physics rooms (sph/, gravity/, integrate/), by hand or nightly, never in CI.

Why a small script and not mutmut 3: Taichi compiles a kernel from its source text (``inspect.getsource`` +
its own AST transformer), so a mutant must be a real edit of the module file; and mutmut 3.10 does not mutate
decorated functions at all (mutmut/mutation/file_mutation.py: "ignore decorated functions", only
@staticmethod/@classmethod excepted), i.e. it would skip every ``@ti.kernel`` and ``@ti.func`` body, which is
where the physics is.  This script uses the standard library's ``ast`` only to *locate* nodes; the mutant is
the original file with one source span replaced, written into a private copy of the repository (git's tracked
and untracked-not-ignored files), and the module's fast tests (benchmarks/mutation/config.toml) run on it.

Mutation operators, on physics lines only (function bodies; not docstrings, decorators, annotations,
subscript indices, ``range``/``ti.static`` arguments or module-level tables):
  binop     a + b <-> a - b,  a * b <-> a / b,  a ** b -> a * b
  sign      -x -> x
  augassign +=  <-> -=,  *= <-> /=
  const     a float literal c != 0 -> 2c   (a factor-2 error)
  compare   < <-> >,  <= <-> >=,  == <-> !=

A mutant is *killed* when a test fails (or errors, or runs past the timeout), *survived* when they all
pass.  Each run appends one JSON line per mutant to --out, so an interrupted run resumes where it stopped.

  python benchmarks/mutation/mutate.py --list                      # count the mutants, run nothing
  python benchmarks/mutation/mutate.py --module taisph/sph/hydro.py --sample 10
  python benchmarks/mutation/mutate.py --report                    # per-module table of --out
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

import tomllib

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]

_BINOP_SWAP = {ast.Add: ("-", "Add->Sub"), ast.Sub: ("+", "Sub->Add"), ast.Mult: ("/", "Mult->Div"),
               ast.Div: ("*", "Div->Mult"), ast.Pow: ("*", "Pow->Mult")}
_AUG = {ast.Add: ("+=", "-="), ast.Sub: ("-=", "+="), ast.Mult: ("*=", "/="), ast.Div: ("/=", "*=")}
_CMP_SWAP = {ast.Lt: (">", "Lt->Gt"), ast.Gt: ("<", "Gt->Lt"), ast.LtE: (">=", "LtE->GtE"),
             ast.GtE: ("<=", "GtE->LtE"), ast.Eq: ("!=", "Eq->NotEq"), ast.NotEq: ("==", "NotEq->Eq")}
_NOT_PHYSICS_CALLS = {"range", "static", "zero", "identity", "ndarray", "template", "field", "Vector",
                      "Matrix", "len", "print", "isinstance", "getattr", "setattr", "format"}


@dataclass(frozen=True)
class Mutant:
    module: str
    line: int
    col: int          # byte offsets, as ast gives them
    end_line: int
    end_col: int
    operator: str
    original: str
    replacement: str

    @property
    def ident(self) -> str:
        return f"{self.module}:{self.line}:{self.col}-{self.end_line}:{self.end_col}:{self.operator}"


def _seg(src: str, node: ast.AST) -> str:
    s = ast.get_source_segment(src, node)
    assert s is not None
    return s


def _call_name(node: ast.Call) -> str:
    f = node.func
    return f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""


def _excluded_nodes(tree: ast.Module) -> set[int]:
    """ids of nodes that are not physics: docstrings, decorators, signatures, indices, loop ranges, tables."""
    out: set[int] = set()

    def drop(n: ast.AST) -> None:
        out.update(id(x) for x in ast.walk(n))

    for node in tree.body:        # module level: imports, constants, tables, layouts
        if not isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            drop(node)
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            for d in node.decorator_list:
                drop(d)
            if not isinstance(node, ast.ClassDef):
                drop(node.args)
                if node.returns is not None:
                    drop(node.returns)
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                drop(body[0])
        elif isinstance(node, ast.Subscript):
            drop(node.slice)
        elif isinstance(node, ast.Call) and _call_name(node) in _NOT_PHYSICS_CALLS:
            drop(node)
        elif isinstance(node, (ast.AnnAssign, ast.arg)) and getattr(node, "annotation", None) is not None:
            drop(node.annotation)
        elif isinstance(node, (ast.Raise, ast.Assert, ast.JoinedStr)):
            drop(node)
    return out


def generate(module: str) -> list[Mutant]:
    """Every mutant of the physics lines of ``module`` (a path relative to the repository root)."""
    src = (ROOT / module).read_text()
    tree = ast.parse(src)
    skip = _excluded_nodes(tree)
    found: list[tuple[ast.AST, str, str]] = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOP_SWAP:
            op, name = _BINOP_SWAP[type(node.op)]
            found.append((node, f"binop {name}", f"(({_seg(src, node.left)}) {op} ({_seg(src, node.right)}))"))
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            found.append((node, "sign -x->x", f"({_seg(src, node.operand)})"))
        elif isinstance(node, ast.AugAssign) and type(node.op) in _AUG:
            old, new = _AUG[type(node.op)]
            found.append((node, f"augassign {old}->{new}",
                          f"{_seg(src, node.target)} {new} ({_seg(src, node.value)})"))
        elif isinstance(node, ast.Constant) and type(node.value) is float and node.value != 0.0:
            found.append((node, "const c->2c", repr(2.0 * node.value)))
        elif isinstance(node, ast.Compare) and len(node.ops) == 1 and type(node.ops[0]) in _CMP_SWAP:
            op, name = _CMP_SWAP[type(node.ops[0])]
            found.append((node, f"compare {name}",
                          f"({_seg(src, node.left)}) {op} ({_seg(src, node.comparators[0])})"))
    mutants = []
    for node, name, repl in found:
        m = Mutant(module, node.lineno, node.col_offset, node.end_lineno, node.end_col_offset, name,
                   _seg(src, node), repl)
        try:
            ast.parse(apply(src, m))
        except SyntaxError:
            continue
        mutants.append(m)
    return sorted(mutants, key=lambda m: (m.line, m.col, m.operator))


def apply(src: str, m: Mutant) -> str:
    """The module source with the mutant's span (byte offsets per line, as ast reports them) replaced."""
    lines = src.encode().splitlines(keepends=True)
    start = sum(len(x) for x in lines[:m.line - 1]) + m.col
    end = sum(len(x) for x in lines[:m.end_line - 1]) + m.end_col
    b = src.encode()
    assert b[start:end].decode() == m.original
    return (b[:start] + m.replacement.encode() + b[end:]).decode()


def sample(mutants: list[Mutant], n: int, seed: int, module: str) -> list[Mutant]:
    rng = random.Random(seed + zlib.crc32(module.encode()))
    return sorted(rng.sample(mutants, min(n, len(mutants))), key=lambda m: (m.line, m.col))


def _copy_repo(dest: Path) -> None:
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, check=True,
                           capture_output=True, text=True).stdout.split("\n")
    for f in files:
        if f and (ROOT / f).is_file():
            (dest / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, dest / f)


def _pytest(copy: Path, tests: list[str], timeout: float) -> tuple[str, float, str]:
    env = dict(os.environ, PYTHONPATH=str(copy))
    t0 = time.monotonic()
    try:
        r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests],
                           cwd=copy, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", time.monotonic() - t0, ""
    tail = [ln for ln in r.stdout.splitlines() if ln.startswith(("FAILED", "ERROR"))][:1]
    return ("survived" if r.returncode == 0 else "killed"), time.monotonic() - t0, (tail[0] if tail else "")


def run(modules: dict[str, list[str]], n: int, seed: int, factor: float, out: Path, only: set[str]) -> None:
    done = {json.loads(ln)["ident"] for ln in out.read_text().splitlines()} if out.exists() else set()
    with tempfile.TemporaryDirectory(prefix="taisph-mut-") as tmp:
        copy = Path(tmp)
        _copy_repo(copy)
        for module, tests in modules.items():
            every = generate(module)
            todo = [m for m in every if m.ident in only] if only else sample(every, n, seed, module)
            todo = [m for m in todo if m.ident not in done]
            if not todo:
                continue
            if only:      # re-checking named mutants (e.g. after a new test): no baseline run, a fixed timeout
                status, base, why = "survived", 1800.0 / factor, ""
            else:
                status, base, why = _pytest(copy, tests, 1800.0)
            print(f"{module}: {len(every)} mutants, running {len(todo)}"
                  + ("" if only else f"; baseline {status} in {base:.0f} s"), flush=True)
            if status != "survived":
                print(f"  baseline fails ({why}); module skipped", flush=True)
                continue
            src = (copy / module).read_text()
            try:
                for m in todo:
                    (copy / module).write_text(apply(src, m))
                    status, secs, why = _pytest(copy, tests, factor * base + 60.0)
                    rec = dict(asdict(m), ident=m.ident, status=status, seconds=round(secs, 1), killed_by=why,
                               generated=len(every), tests=tests, seed=seed)
                    with out.open("a") as fh:
                        fh.write(json.dumps(rec) + "\n")
                    print(f"  {status:8s} {secs:5.0f} s  {m.ident}  {m.original!r} -> {m.replacement!r}",
                          flush=True)
            finally:
                (copy / module).write_text(src)


def report(out: Path, modules: dict[str, list[str]]) -> str:
    recs = [json.loads(ln) for ln in out.read_text().splitlines()] if out.exists() else []
    rows = ["| module | generated | run | killed | survived | timeout |", "|---|---:|---:|---:|---:|---:|"]
    for module in modules:
        rs = [r for r in recs if r["module"] == module]
        if not rs:
            continue
        c = {s: sum(r["status"] == s for r in rs) for s in ("killed", "survived", "timeout")}
        rows.append(f"| {module} | {len(generate(module))} | {len(rs)} | {c['killed']} | {c['survived']} "
                    f"| {c['timeout']} |")
    surv = [f"- `{r['ident']}`: `{r['original']}` -> `{r['replacement']}`" for r in recs if r["status"] == "survived"]
    return "\n".join(rows + ["", "Survivors:", *(surv or ["- none"])])


def main() -> None:
    cfg = tomllib.loads((HERE / "config.toml").read_text())
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--module", action="append", help="only these modules (repeatable)")
    ap.add_argument("--sample", type=int, default=cfg["sample"], help="mutants per module")
    ap.add_argument("--seed", type=int, default=cfg["seed"])
    ap.add_argument("--only", action="append", default=[], help="run exactly this mutant ident (repeatable)")
    ap.add_argument("--out", type=Path, default=HERE / "last_run.jsonl")
    ap.add_argument("--list", action="store_true", help="print the mutant counts (and --verbose: all) only")
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--report", action="store_true", help="summarise --out as a markdown table")
    a = ap.parse_args()
    modules = {k: v for k, v in cfg["modules"].items() if not a.module or k in a.module}
    for k in [k for k in modules if not (ROOT / k).is_file()]:
        print(f"config.toml: module {k} does not exist (moved?); skipped", file=sys.stderr)
        del modules[k]
    if a.only:
        modules = {k: v for k, v in modules.items() if any(o.startswith(k + ":") for o in a.only)}
    if a.list:
        for module in modules:
            ms = generate(module)
            print(f"{module}: {len(ms)}")
            for m in ms if a.verbose else []:
                print(f"  {m.ident}  {m.original!r} -> {m.replacement!r}")
        return
    if a.report:
        print(report(a.out, modules))
        return
    run(modules, a.sample, a.seed, cfg["timeout_factor"], a.out, set(a.only))


if __name__ == "__main__":
    main()
