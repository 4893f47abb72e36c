<?xml version="1.0"?>
<!--
  MAVLink dialect of the MBA SITL project (Multi-Body HALE aircraft: N rigid aircraft joined wing tip
  to wing tip). It includes the standard common set and adds the messages of the SITL <-> autopilot
  lockstep link and of the autopilot's formation telemetry. All quantities are SI (the units attribute
  of every field), angles in rad, times in us since the start of the simulation.
  Aircraft indices k are 0-based (0 = left wing tip, see docs/conventions.md).
  The include is resolved by autopilot/interface/mavlink/generate.py against the common.xml that ships with pymavlink.
-->
<mavlink>
  <include>common.xml</include>
  <version>1</version>
  <dialect>0</dialect>
  <enums>
    <enum name="MBA_SIM_EVENT_TYPE">
      <description>Event injected into the simulation by MBA_SIM_EVENT. Sensor faults act on one sensor (MBA_SENSOR_ID) of one aircraft from its next sample on and last until MBA_SIM_EVENT_TYPE_SENSOR_CLEAR; actuator faults act on one control channel of one aircraft until MBA_SIM_EVENT_TYPE_ACTUATOR_FREE.</description>
      <entry value="1" name="MBA_SIM_EVENT_TYPE_GUST">
        <description>Discrete 1-cosine gust over the whole formation: params[0..2] peak wind velocity north, east, down (m/s), params[3] duration (s).</description>
      </entry>
      <entry value="2" name="MBA_SIM_EVENT_TYPE_TURBULENCE_ON">
        <description>Start continuous turbulence: params[0] rms intensity (m/s), params[1] scale length (m); 0 selects the airframe default.</description>
      </entry>
      <entry value="3" name="MBA_SIM_EVENT_TYPE_TURBULENCE_OFF">
        <description>Stop continuous turbulence. No parameters.</description>
      </entry>
      <entry value="4" name="MBA_SIM_EVENT_TYPE_SENSOR_FREEZE">
        <description>The sensor repeats its previous output. No parameters.</description>
      </entry>
      <entry value="5" name="MBA_SIM_EVENT_TYPE_SENSOR_BIAS">
        <description>Add a bias step to the sensor output: params[0..2] bias of its first three components in SI units of the sensor (a scalar sensor uses params[0]; GPS: NED position, m).</description>
      </entry>
      <entry value="6" name="MBA_SIM_EVENT_TYPE_SENSOR_DROPOUT">
        <description>The sensor stops producing valid samples. No parameters.</description>
      </entry>
      <entry value="7" name="MBA_SIM_EVENT_TYPE_SENSOR_CLEAR">
        <description>Clear every fault of the sensor (freeze, bias, dropout). No parameters.</description>
      </entry>
      <entry value="8" name="MBA_SIM_EVENT_TYPE_ACTUATOR_STUCK">
        <description>The control channel stays at params[0] (rad for surfaces, N for thrust); NaN holds its current position.</description>
      </entry>
      <entry value="9" name="MBA_SIM_EVENT_TYPE_ACTUATOR_FREE">
        <description>The control channel follows its commands again. No parameters.</description>
      </entry>
      <entry value="10" name="MBA_SIM_EVENT_TYPE_HOLD">
        <description>Lockstep breakpoint: the SITL stops before the frame at start_time_usec (the first frame at or after it) and sends this event back to the sender, start_time_usec the held frame's time, until MBA_SIM_EVENT_TYPE_RELEASE. What a ground station sends while the SITL is held reaches the autopilot's flight code before that frame's loop, whatever the wall-clock timing. Ignored in real time. No parameters.</description>
      </entry>
      <entry value="11" name="MBA_SIM_EVENT_TYPE_RELEASE">
        <description>End a hold (MBA_SIM_EVENT_TYPE_HOLD): the SITL goes on with the held frame. No parameters.</description>
      </entry>
    </enum>
    <enum name="MBA_SENSOR_ID">
      <description>Sensor of one aircraft, numbered as sitl.models.sensors.SENSORS.</description>
      <entry value="0" name="MBA_SENSOR_ID_GYRO">
        <description>Rate gyro (HIL_SENSOR xgyro..zgyro).</description>
      </entry>
      <entry value="1" name="MBA_SENSOR_ID_ACCEL">
        <description>Accelerometer (HIL_SENSOR xacc..zacc).</description>
      </entry>
      <entry value="2" name="MBA_SENSOR_ID_MAG">
        <description>Magnetometer (HIL_SENSOR xmag..zmag).</description>
      </entry>
      <entry value="3" name="MBA_SENSOR_ID_BARO">
        <description>Static pressure (HIL_SENSOR abs_pressure, pressure_alt).</description>
      </entry>
      <entry value="4" name="MBA_SENSOR_ID_TEMPERATURE">
        <description>Static air temperature (HIL_SENSOR temperature).</description>
      </entry>
      <entry value="5" name="MBA_SENSOR_ID_AIRSPEED">
        <description>Pitot airspeed (HIL_SENSOR diff_pressure).</description>
      </entry>
      <entry value="6" name="MBA_SENSOR_ID_GPS">
        <description>GPS receiver (HIL_GPS).</description>
      </entry>
      <entry value="7" name="MBA_SENSOR_ID_ENCODER">
        <description>Encoders of the aircraft's joint to its parent (MBA_JOINT_ENCODERS).</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="42200" name="MBA_FRAME">
      <description>SITL to autopilot: closes one frame. Sent last in every frame, after the msg_count sensor (and truth) messages of that frame; a lockstep SITL then waits for MBA_ACTUATOR_COMMANDS answering frame_no.</description>
      <field type="uint32_t" name="frame_no">Frame counter, +1 per simulation step.</field>
      <field type="uint64_t" name="time_usec" units="us">Simulation time of the frame (the autopilot's clock in lockstep).</field>
      <field type="uint16_t" name="msg_count">Number of messages of the frame sent before this one.</field>
      <field type="uint8_t" name="attempt">0 for the first transmission of the frame, incremented by every resend after a timeout.</field>
      <extensions/>
      <field type="uint64_t" name="link_token">The run's secret link token (autopilot.interface.link): a frame whose token differs is dropped as forged; 0 on a link run without a token.</field>
    </message>
    <message id="42201" name="MBA_ACTUATOR_COMMANDS">
      <description>Autopilot to SITL: actuator commands answering frame frame_no. Channel 5 k + c is channel c (flap_left, flap_right, elevator, rudder, thrust) of aircraft k, as autopilot.interface.channels.channel_names(n).</description>
      <field type="uint32_t" name="frame_no">Frame answered (MBA_FRAME.frame_no).</field>
      <field type="uint64_t" name="time_usec" units="us">Autopilot time of the commands.</field>
      <field type="float[50]" name="commands">Commands: surfaces in rad (trailing edge down positive; rudder trailing edge left positive), thrust in N. Entries from count on are 0.</field>
      <field type="uint8_t" name="count">Number of valid entries of commands (5 N).</field>
      <extensions/>
      <field type="uint64_t" name="link_token">The run's secret link token, as in MBA_FRAME: commands whose token differs are dropped as forged.</field>
    </message>
    <message id="42202" name="MBA_JOINT_ENCODERS">
      <description>SITL to autopilot: joint angle encoders of the formation.</description>
      <field type="uint64_t" name="time_usec" units="us">Sample time.</field>
      <field type="float[18]" name="angles" units="rad">(phi, theta) of every non-root aircraft in increasing aircraft index (the order of q[7:] in docs/conventions.md); NaN where an encoder has dropped out.</field>
      <field type="uint8_t" name="count">Number of valid entries of angles (2 (N - 1)).</field>
    </message>
    <message id="42203" name="MBA_TRUTH">
      <description>SITL ground truth of one aircraft, for logs and tests only: the autopilot's estimator must not use it (its link layer hands it over like any other message; flight code must ignore it).</description>
      <field type="uint64_t" name="time_usec" units="us">Simulation time.</field>
      <field type="uint8_t" name="aircraft">Aircraft index k (0-based).</field>
      <field type="float[4]" name="q">Attitude quaternion body to NED, scalar first.</field>
      <field type="float" name="rollspeed" units="rad/s">Body rate p (relative to NED, body axes).</field>
      <field type="float" name="pitchspeed" units="rad/s">Body rate q.</field>
      <field type="float" name="yawspeed" units="rad/s">Body rate r.</field>
      <field type="float" name="x" units="m">CG position north.</field>
      <field type="float" name="y" units="m">CG position east.</field>
      <field type="float" name="z" units="m">CG position down.</field>
      <field type="float" name="vx" units="m/s">CG velocity north.</field>
      <field type="float" name="vy" units="m/s">CG velocity east.</field>
      <field type="float" name="vz" units="m/s">CG velocity down.</field>
      <field type="float" name="airspeed" units="m/s">True airspeed at the CG.</field>
      <field type="float" name="alpha" units="rad">Angle of attack at the CG.</field>
      <field type="float" name="beta" units="rad">Sideslip angle at the CG.</field>
      <extensions/>
      <field type="float" name="stall_margin">Worst local stall margin of the aircraft: the largest c_l / c_l,max over its wing strips (vortex-lattice section lift coefficient over its maximum; 1 = local stall). NaN without wing strips.</field>
      <field type="uint8_t" name="stall_strip">Where it occurs: index of that strip among the formation's wing strips in spanwise order, left wing tip of aircraft 0 = 0 (the wing_strips of the truth log, sitl/executive/truthlog.py); 255 = none.</field>
    </message>
    <message id="42204" name="MBA_FORMATION_SHAPE">
      <description>Autopilot to GCS: estimated shape of the formation.</description>
      <field type="uint64_t" name="time_usec" units="us">Estimate time.</field>
      <field type="float[9]" name="bank_diff" units="rad">Bank angle of aircraft k + 1 minus bank angle of aircraft k, k = 0..N-2.</field>
      <field type="float[9]" name="pitch_diff" units="rad">Pitch angle of aircraft k + 1 minus pitch angle of aircraft k, k = 0..N-2.</field>
      <field type="float" name="min_airspeed" units="m/s">Lowest local true airspeed over the formation.</field>
      <field type="float" name="max_yaw_rate" units="rad/s">Largest yaw rate magnitude over the aircraft.</field>
      <field type="uint8_t" name="count">Number of valid entries of bank_diff and pitch_diff (N - 1).</field>
      <extensions/>
      <field type="float[10]" name="local_airspeed" units="m/s">Estimated true airspeed at the centre of aircraft k (k = 0..N-1): formation airspeed minus yaw rate times the aircraft's spanwise distance from the formation centre (positive right). Entries from N on are NaN.</field>
      <field type="float[10]" name="stall_margin">Estimated stall margin of aircraft k (k = 0..N-1), c_l / c_l,max: c_l = 2 m a_z / (rho V^2 S) from the aircraft's own accelerometer (normal specific force a_z, low-passed), pitot airspeed V and air density rho (baro and temperature), m its mass, S its wing area, over the wing's c_l,max. An aircraft-mean lift coefficient (tail load included), not the worst strip. NaN from N on and where a sensor is missing.</field>
    </message>
    <message id="42205" name="MBA_LOOP_TIMING">
      <description>Autopilot to GCS: timing of the control loop since its start.</description>
      <field type="uint64_t" name="time_usec" units="us">Autopilot time.</field>
      <field type="uint32_t" name="loop_count">Loops run.</field>
      <field type="uint32_t" name="overruns">Loops whose period exceeded SCHED_OVERRUN periods.</field>
      <field type="uint32_t" name="period_mean" units="us">Mean loop period.</field>
      <field type="uint32_t" name="period_max" units="us">Largest loop period.</field>
      <field type="uint32_t" name="period_p99" units="us">99th percentile of the loop period.</field>
      <field type="uint32_t" name="compute_mean" units="us">Mean compute time of one loop.</field>
      <field type="uint32_t" name="compute_max" units="us">Largest compute time of one loop.</field>
      <field type="uint32_t" name="compute_p99" units="us">99th percentile of the compute time.</field>
    </message>
    <message id="42206" name="MBA_SIM_EVENT">
      <description>Control channel to SITL: inject an event (gust, turbulence, sensor or actuator fault) at simulation time start_time_usec.</description>
      <field type="uint64_t" name="start_time_usec" units="us">Simulation time at which the event starts; 0 = at the next step.</field>
      <field type="uint8_t" name="event" enum="MBA_SIM_EVENT_TYPE">Event type.</field>
      <field type="uint8_t" name="aircraft">Aircraft index k (0-based) of a sensor or actuator event; ignored by formation-wide events.</field>
      <field type="uint8_t" name="channel">Sensor (MBA_SENSOR_ID) of a sensor event, or control channel of the aircraft (0 flap_left, 1 flap_right, 2 elevator, 3 rudder, 4 thrust) of an actuator event.</field>
      <field type="float[4]" name="params">Event parameters, see MBA_SIM_EVENT_TYPE (SI units).</field>
      <extensions/>
      <field type="uint64_t" name="link_token">The run's secret link token, as in MBA_FRAME: a SITL started with a link key drops events whose token differs.</field>
    </message>
  </messages>
</mavlink>
