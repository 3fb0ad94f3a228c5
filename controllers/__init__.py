"""Trajectory tracking: vehicle models, the LTV-MPC on OSQP, reference controllers, tuning."""
