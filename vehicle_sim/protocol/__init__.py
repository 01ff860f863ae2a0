"""MAVLink conventions both ends share: mission items, geodesy, angles, signing (imports nothing of the simulator)."""
