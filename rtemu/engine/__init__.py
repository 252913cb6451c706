"""The emulator engine: emulated clock and event queue, processors, nodes, deadline monitor.

Submodules are imported explicitly (``rtemu.engine.core``, ``rtemu.engine.run``); nothing is
imported here so that the light parts (core, monitor) load without Numba.
"""
