"""The simulator of the Multi-Body HALE aircraft: plant models (:mod:`sitl.models`), their composition
(:mod:`sitl.plant`), analysis (:mod:`sitl.analysis`), the SITL executive and process (:mod:`sitl.executive`),
the control-law design (:mod:`sitl.design`) and the jobs that drive it with the flight code
(:mod:`sitl.jobs`). It speaks to the flight code only through :mod:`autopilot.interface`."""
