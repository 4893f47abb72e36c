"""Nonlinear multibody plant of the Multi-Body HALE aircraft and its SITL process."""
