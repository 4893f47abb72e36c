"""The project's MAVLink 2 dialect: ``common.xml`` plus the MBA messages of ``mba.xml``.

``dialect`` is the module mavgen generated from ``mba.xml`` (``mba_dialect.py``, committed; regenerate
with ``python -m autopilot.interface.mavlink.generate``). Project messages (ids 42200-42206):

- ``MBA_FRAME`` (SITL -> autopilot): closes a frame of sensor messages (frame_no, time_usec, msg_count,
  attempt);
- ``MBA_ACTUATOR_COMMANDS`` (autopilot -> SITL): the 5 N commands answering a frame;
- ``MBA_JOINT_ENCODERS`` (SITL -> autopilot): the 2 (N - 1) joint angles;
- ``MBA_TRUTH`` (SITL -> logs and tests): ground truth of one aircraft, never for the estimator
  (extensions: its worst wing strip's c_l / c_l,max ``stall_margin`` and where, ``stall_strip``);
- ``MBA_FORMATION_SHAPE``, ``MBA_LOOP_TIMING`` (autopilot -> GCS): formation shape (extensions: local
  airspeeds, the estimated ``stall_margin`` c_l / c_l,max of every aircraft) and loop timing;
- ``MBA_SIM_EVENT`` (control channel -> SITL): gusts, turbulence, sensor and actuator faults.

Standard messages used by the link: ``HIL_SENSOR`` and ``HIL_GPS`` (``id`` = aircraft index 0..N-1) and
``HIL_STATE_QUATERNION`` (truth of the root aircraft).

Identities on the link: both ends are system ``SYSTEM_ID`` (one vehicle); the SITL speaks as component
``SITL_COMPONENT_ID`` (MAV_COMP_ID_PERIPHERAL: it stands in for the sensor and servo hardware) and the
autopilot as ``AUTOPILOT_COMPONENT_ID`` (MAV_COMP_ID_AUTOPILOT1).
"""

import sys

# The generated dialect is 1.8 MB of source: compiling it costs every process 0.6 s, reading its cached
# bytecode 0.06 s. So its bytecode is cached (__pycache__, beside it) even where PYTHONDONTWRITEBYTECODE
# is set, as it is on the project's machines; the flag is restored at once (a failed import ends the process).
_dont_write_bytecode, sys.dont_write_bytecode = sys.dont_write_bytecode, False
from autopilot.interface.mavlink import mba_dialect as dialect  # noqa: E402

sys.dont_write_bytecode = _dont_write_bytecode

SYSTEM_ID = 1
"""MAVLink system id of the vehicle (SITL and autopilot alike)."""
SITL_COMPONENT_ID = dialect.MAV_COMP_ID_PERIPHERAL
"""Component id of the SITL process (158)."""
AUTOPILOT_COMPONENT_ID = dialect.MAV_COMP_ID_AUTOPILOT1
"""Component id of the autopilot process (1)."""

PROJECT_MESSAGES = ("MBA_FRAME", "MBA_ACTUATOR_COMMANDS", "MBA_JOINT_ENCODERS", "MBA_TRUTH",
                    "MBA_FORMATION_SHAPE", "MBA_LOOP_TIMING", "MBA_SIM_EVENT")
"""Names of the messages ``mba.xml`` adds to ``common.xml``."""


def array_length(cls, field: str) -> int:
    """Length of array ``field`` of a message class (0 for a scalar); ``array_lengths`` is in wire order."""
    return cls.array_lengths[cls.ordered_fieldnames.index(field)]


MAX_CHANNELS = array_length(dialect.MAVLink_mba_actuator_commands_message, "commands")
"""Capacity of MBA_ACTUATOR_COMMANDS.commands: 5 channels x 10 aircraft."""
MAX_JOINT_ANGLES = array_length(dialect.MAVLink_mba_joint_encoders_message, "angles")
"""Capacity of MBA_JOINT_ENCODERS.angles: 2 angles x 9 joints."""
