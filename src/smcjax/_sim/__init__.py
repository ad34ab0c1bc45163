"""Closed loops and their rollouts: building a scenario's loop, the loop itself, fixed-step and
diffrax solvers, and the metrics accumulated along a rollout."""
