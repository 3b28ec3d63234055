"""Live runs of real or virtual robots: the run log, the learned-model store, the drive loop."""
