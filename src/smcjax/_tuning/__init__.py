"""Tuning: swarm costs, the MPSO/PSO tune, gradient refinement, robust grids, and the
sharding and memory checks they share."""
