"""Ground station: learn subgoals from a demonstration and fly them over MAVLink."""
