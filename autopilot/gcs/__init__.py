"""Ground-station interface of the autopilot: MAVLink 2 transport to ground stations (UDP endpoints,
message signing, telemetry log) and the services on top of it."""
