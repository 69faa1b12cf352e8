"""The simulated plant: modules, workpieces, clock, faults, and its REST control services."""
