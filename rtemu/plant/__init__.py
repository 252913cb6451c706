"""The PUMA 560 plant: parameter table, compiled dynamics, drive chain, simulator, trajectories."""

from rtemu.plant.params import Param
from rtemu.plant.robot import QN, QR, QS, QZ, Puma560

__all__ = ["QN", "QR", "QS", "QZ", "Param", "Puma560"]
