"""Simulation: the compiled flight loop, the generic plug-in loop, the flight log and metrics."""
