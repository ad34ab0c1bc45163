"""Chattering predicted before it is simulated: describing functions of the switching laws,
their harmonic balance behind the actuator's lag and the sample-and-hold, the measured cycle
of a simulation, and sweeps over lag and sample time (docs/derivations.md, "Chattering
prediction")."""
