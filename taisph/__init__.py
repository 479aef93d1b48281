"""taisph: SPH for colliding solid, self-gravitating bodies, in Taichi, with a REBOUND hand-off.

A command's stdout is its result (a table, the paths it wrote), which scripts read and batch jobs redirect.
Taichi prints a banner there when it is imported ("[Taichi] version ..."), in the command and in every
worker process of a campaign, which all share that stdout: a sweep's table came with two lines of it per
worker, and more in the middle of it for a worker restarted.  Importing taisph turns the banner off
(Taichi's ``ENABLE_TAICHI_HEADER_PRINT``, unless it is set already; the worker processes inherit it), and
``taisph --version`` names the versions it gave.  ``ti.init``'s own line ("[Taichi] Starting on arch=x64")
is dropped: the commands name the backend on stderr (:func:`taisph.runtime.init`).
"""

import os

__version__ = "0.1.0"

os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
