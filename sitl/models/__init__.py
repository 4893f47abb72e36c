"""Models of the plant, one per physical subsystem: multibody equations, vortex lattice and formation
aerodynamics, actuators, engines, wind, sensors, wing-strip stall margins."""
