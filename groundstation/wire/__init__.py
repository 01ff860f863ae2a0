"""MAVLink as it is on the wire and in telemetry logs: the dialect, message decoding into vehicle state, tlog files.

The lowest layer of the ground station: it imports nothing else of it, so every layer may read MAVLink."""
