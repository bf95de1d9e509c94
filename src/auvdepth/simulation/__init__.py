"""Simulation: the one sampled-data loop law, the linear (exact ZOH) and nonlinear (RK4)
simulators, batches of variants, their inputs and step metrics."""
