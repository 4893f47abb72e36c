"""Jobs that drive the plant and the flight code together: the ``mba`` command line (:mod:`.cli`), the
headless flight (:mod:`.fly`), the scripted ground station (:mod:`.autotest`), benchmarks
(:mod:`.bench`) and flight reports (:mod:`.report`). The only room of ``sitl`` that may import the
flight code (``autopilot`` beyond :mod:`autopilot.interface`)."""
