"""Flight code of the Multi-Body HALE aircraft (estimation, control laws, modes)."""
