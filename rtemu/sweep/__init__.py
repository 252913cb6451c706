"""Design-space sweeps: a grid of scenario variants run as pure ``point -> row`` functions on a
local process pool or a Dask cluster, with a results table and a budget map."""

from rtemu.sweep.driver import SweepResult, run_sweep
from rtemu.sweep.point import PointTask, run_point
from rtemu.sweep.spec import Point, Sweep, load_sweep, sweep_names

__all__ = ["Point", "PointTask", "Sweep", "SweepResult", "load_sweep", "run_point", "run_sweep",
           "sweep_names"]
