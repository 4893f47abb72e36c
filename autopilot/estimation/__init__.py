"""State estimation of the formation: attitude and rates of every aircraft, navigation of the formation.

Flight code, free of I/O: typed samples of :mod:`autopilot.messages` in, an :class:`Estimate` out. One
attitude is estimated from gravity and the earth field, the root's (the main aircraft); every other
aircraft's follows through the joint chain measured by the encoders. Modules:

- :mod:`.kinematics`: quaternions, DCMs, the joint rotation, gravity, the generic EKF kernels;
- :mod:`.monitor`: stale, frozen and gated sensors (EKF_GATE_SIGMA, SENS_STALE_PER);
- :mod:`.joints`: the joint filters (relative attitude and the child's gyro bias, per joint);
- :mod:`.attitude`: the root attitude filter (all accelerometers and magnetometers through the chain);
- :mod:`.navigation`: the navigation filter (position, velocity, wind, baro offset of the root CG);
- :mod:`.estimator`: :class:`Estimator`, which runs them in order and publishes the estimate;
- :mod:`.tuning`: our assumed tuning figures (the sensors' noise and rates are parameters).

Equations, monitoring rules and the findings behind them: docs/estimator-notes.md.
"""

from ..messages import Estimate
from .estimator import Estimator
from .monitor import gate_value

__all__ = ["Estimate", "Estimator", "gate_value"]
