"""Software-in-the-loop planar variable-pitch quadrotor, spoken to over MAVLink/UDP."""
