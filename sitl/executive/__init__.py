"""The SITL executive (:mod:`.simulator`), its MAVLink process (:mod:`.process`), scenario files
(:mod:`.scenario`) and the ground-truth log (:mod:`.truthlog`)."""
