"""The execution layer: Dask for batches of independent runs (the only package that imports dask).

:class:`Engine` (embedded ``LocalCluster`` or a running scheduler), the generic task
:func:`run_scenario`, and the SPH collision outcome :func:`resolve_sph` of the N-body collision loop.
"""

from taisph.parallel.engine import Engine, SchedulerError, SchedulerLost, TaichiRuntime
from taisph.parallel.sph_collision import collision_scenario, resolve_sph, scenario_hash
from taisph.parallel.tasks import run_scenario

__all__ = ["Engine", "SchedulerError", "SchedulerLost", "TaichiRuntime", "collision_scenario", "resolve_sph",
           "run_scenario", "scenario_hash"]
