"""The emulator engine: emulated clock and event queue, processors, nodes, deadline monitor.

Modules: ``core`` (event queue, integer ns), ``rt`` (wall-clock pacing layer), ``processor``
(jobs, accounting), ``monitor`` (deadline misses and causes), ``frames`` (the frame database as
the engine uses it), ``work`` (compiled joint jobs), ``nodes`` (plant, host, boards),
``system`` (building a scenario's computer), ``run`` (the run loop), ``summary`` and ``budget``
(the static check). Import them explicitly; nothing is imported here, so the light parts load
without Numba.
"""
