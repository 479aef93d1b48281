"""A module of taisph as it was at a git revision, imported beside the current one (the benchmarks' A/B runs).

    old = module_at("83f39ad", "taisph/gravity/tree.py")

``git show REV:PATH`` (run in this checkout) is written to a scratch file and imported under the name
``<stem>_<rev>`` (registered in ``sys.modules``, which dataclasses need).  ``stable=True`` writes it to a
fixed path in the temporary folder, so that Taichi's offline cache, keyed by the source file, hits on a
second run.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def module_at(rev: str, path: str, stable: bool = False):
    src = subprocess.run(["git", "show", f"{rev}:{path}"], cwd=ROOT, check=True, capture_output=True,
                         text=True).stdout
    name = f"{os.path.splitext(os.path.basename(path))[0]}_{rev}".replace("-", "_").replace("~", "_")
    folder = tempfile.gettempdir() if stable else tempfile.mkdtemp(prefix="taisph_ab_")
    file = os.path.join(folder, f"{name}.py")
    with open(file, "w") as f:
        f.write(src)
    spec = importlib.util.spec_from_file_location(name, file)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod
