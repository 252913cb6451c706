"""The PUMA 560 plant: parameter table, compiled dynamics, drive chain, simulator, trajectories."""

from rtemu.plant.params import Param
from rtemu.plant.robot import QN, QR, QS, QZ, Puma560
from rtemu.plant.sim import DEFAULT_SUBSTEP_NS, LimitEvent, PlantSim, PlantState
from rtemu.plant.trajectory import HOME, Trajectory, trajectory, trajectory_from_csv

__all__ = ["DEFAULT_SUBSTEP_NS", "HOME", "QN", "QR", "QS", "QZ", "LimitEvent", "Param",
           "PlantSim", "PlantState", "Puma560", "Trajectory", "trajectory", "trajectory_from_csv"]
