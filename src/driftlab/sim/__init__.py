"""Plants: the thesis's point-mass simulation (§5) (the Sphero model lives in ``driftlab.robot``)."""

from driftlab.sim.pointmass import FEEDS, LOOPS, PointMassRun, run_point_mass, simulate

__all__ = ["FEEDS", "LOOPS", "PointMassRun", "run_point_mass", "simulate"]
