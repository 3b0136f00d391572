"""
ROS-free core of msbs.

parameters, plant physics, sensor model, control laws, estimator, offline simulation.
"""
