<?xml version="1.0"?>
<mavlink>
  <!-- fwswarm: what the ground station and the group controllers tell each other that no common   -->
  <!-- message carries. Everything else on that link is common.xml (HEARTBEAT, PARAM_*, the mission -->
  <!-- protocol for the exclusion fences, STATUSTEXT, TIMESYNC). Documented in docs/protocol.md.    -->
  <!-- Based on ardupilotmega.xml (which includes common.xml), so that ArduPilot's own messages     -->
  <!-- (AHRS, AHRS2, MEMINFO, SIMSTATE, WIND, ...) are known by name wherever this dialect is used. -->
  <!-- Message id range 54800 - 54899 (no public dialect uses it).                                  -->
  <!-- Positions are in the mission's local ENU plane (x east, y north, metres, origin in           -->
  <!-- FWSWARM_ROUTE); doubles where the controller must see exactly what the ground station has.  -->
  <include>ardupilotmega.xml</include>
  <version>1</version>
  <enums>
    <enum name="FWSWARM_AIRCRAFT_STATE">
      <description>What the ground station has concluded about an aircraft.</description>
      <entry value="0" name="FWSWARM_AIRCRAFT_OK">
        <description>Flying under its group controller.</description>
      </entry>
      <entry value="1" name="FWSWARM_AIRCRAFT_BROKEN">
        <description>Broken down: no longer obeys; an obstacle for everyone (the paper's (17)).</description>
      </entry>
      <entry value="2" name="FWSWARM_AIRCRAFT_LOST">
        <description>Lost: collided, or no telemetry; not sensed any more.</description>
      </entry>
    </enum>
    <enum name="FWSWARM_CONTROLLER_STATE">
      <description>Life cycle of a group controller.</description>
      <entry value="0" name="FWSWARM_CONTROLLER_WAITING">
        <description>Waiting for its assignment (slots, route) from the ground station.</description>
      </entry>
      <entry value="1" name="FWSWARM_CONTROLLER_BRINGUP">
        <description>Assigned; bringing its aircraft up (heartbeats, streams, GUIDED, arm, timeout).</description>
      </entry>
      <entry value="2" name="FWSWARM_CONTROLLER_FLYING">
        <description>Every member is up and commanded every control frame.</description>
      </entry>
      <entry value="3" name="FWSWARM_CONTROLLER_DEGRADED">
        <description>Flying, but a member did not come up or a frame went out late.</description>
      </entry>
    </enum>
    <enum name="FWSWARM_ADAPTER">
      <description>How a group controller commands an aircraft.</description>
      <entry value="1" name="FWSWARM_ADAPTER_SPEED_YAWRATE">
        <description>SET_POSITION_TARGET_LOCAL_NED, MAV_FRAME_BODY_NED, type_mask 1479: forward speed + yaw rate.</description>
      </entry>
      <entry value="2" name="FWSWARM_ADAPTER_VELOCITY">
        <description>SET_POSITION_TARGET_LOCAL_NED, MAV_FRAME_LOCAL_NED, type_mask 3527: velocity vector.</description>
      </entry>
      <entry value="3" name="FWSWARM_ADAPTER_ARDUPLANE">
        <description>COMMAND_INT MAV_CMD_GUIDED_CHANGE_HEADING and MAV_CMD_GUIDED_CHANGE_SPEED (ArduPlane GUIDED).</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="54800" name="FWSWARM_SLOT">
      <description>Ground station to group controller: one member of the group and its slot. Sent for every member until the controller reports its assignment complete (FWSWARM_GROUP_STATUS.assigned).</description>
      <field type="uint8_t" name="target_system">Controller system id.</field>
      <field type="uint8_t" name="target_component">Controller component id.</field>
      <field type="uint16_t" name="group_id">Group id.</field>
      <field type="uint8_t" name="member">Member index inside the block, row-major (0 .. n_members - 1).</field>
      <field type="uint8_t" name="n_members">Members of the group.</field>
      <field type="uint8_t" name="block_rows">Rows of the group's block (n_l).</field>
      <field type="uint8_t" name="block_cols">Columns of the group's block (m_k).</field>
      <field type="uint8_t" name="sysid">The member's system id on its network.</field>
      <field type="uint32_t" name="icao">The member's 24-bit ICAO address (unique in the swarm; what ADSB_VEHICLE carries).</field>
      <field type="uint16_t" name="aircraft">The member's global index in the mission (the "who" of events).</field>
      <field type="double" name="slot_x" units="m">Slot offset from the reference point q^r, east.</field>
      <field type="double" name="slot_y" units="m">Slot offset from the reference point q^r, north.</field>
    </message>
    <message id="54801" name="FWSWARM_ROUTE">
      <description>Ground station to group controller: the reference q^r(t) = q0 + v (t - t0) and the geodetic origin of the local ENU plane.</description>
      <field type="uint8_t" name="target_system">Controller system id.</field>
      <field type="uint8_t" name="target_component">Controller component id.</field>
      <field type="uint32_t" name="t0_ms" units="ms">time_boot_ms at which q^r = q0.</field>
      <field type="double" name="q0_x" units="m">q^r(t0), east.</field>
      <field type="double" name="q0_y" units="m">q^r(t0), north.</field>
      <field type="double" name="v_x" units="m/s">Reference velocity p^r, east.</field>
      <field type="double" name="v_y" units="m/s">Reference velocity p^r, north.</field>
      <field type="double" name="origin_lat" units="deg">Latitude of the ENU origin.</field>
      <field type="double" name="origin_lon" units="deg">Longitude of the ENU origin.</field>
      <field type="float" name="origin_alt" units="m">Altitude (AMSL) of the ENU origin.</field>
    </message>
    <message id="54802" name="FWSWARM_TICK">
      <description>Ground station to group controller, every tick frame: what applies from frame effective_ms on (the planner's slot offset of the group, and how many FWSWARM_NOTICE were sent so far). In lockstep a controller computes a tick frame only with its tick, so everything the ground station says takes effect at a defined frame.</description>
      <field type="uint8_t" name="target_system">Controller system id.</field>
      <field type="uint8_t" name="target_component">Controller component id.</field>
      <field type="uint32_t" name="effective_ms" units="ms">time_boot_ms of the frame from which this applies.</field>
      <field type="uint16_t" name="group_id">Group id.</field>
      <field type="uint16_t" name="notices">FWSWARM_NOTICE messages sent to this controller so far (all with effective_ms at or before this tick).</field>
      <field type="double" name="off_x" units="m">Slot offset of the whole group, east.</field>
      <field type="double" name="off_y" units="m">Slot offset of the whole group, north.</field>
      <field type="double" name="off_vx" units="m/s">Slot velocity offset, east.</field>
      <field type="double" name="off_vy" units="m/s">Slot velocity offset, north.</field>
    </message>
    <message id="54803" name="FWSWARM_NOTICE">
      <description>Ground station to group controller: an aircraft's state changed (a breakdown detected, an aircraft lost). Applies from frame effective_ms on.</description>
      <field type="uint8_t" name="target_system">Controller system id.</field>
      <field type="uint8_t" name="target_component">Controller component id.</field>
      <field type="uint32_t" name="effective_ms" units="ms">time_boot_ms of the frame from which this applies.</field>
      <field type="uint16_t" name="seq">Number of this notice (1, 2, ... per controller).</field>
      <field type="uint32_t" name="icao">The aircraft's ICAO address.</field>
      <field type="uint16_t" name="aircraft">The aircraft's global index.</field>
      <field type="uint8_t" name="state" enum="FWSWARM_AIRCRAFT_STATE">New state.</field>
    </message>
    <message id="54804" name="FWSWARM_GROUP_STATUS">
      <description>Group controller to ground station, a few times per second: what the controller is doing.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Frame last computed.</field>
      <field type="uint16_t" name="group_id">Group id.</field>
      <field type="uint8_t" name="state" enum="FWSWARM_CONTROLLER_STATE">Controller state.</field>
      <field type="uint8_t" name="assigned">1 when every member's slot and the route are known.</field>
      <field type="uint8_t" name="members">Members assigned.</field>
      <field type="uint8_t" name="controlled">Members commanded in the last frame (alive, not broken down).</field>
      <field type="uint8_t" name="adapter" enum="FWSWARM_ADAPTER">Adapter of the first member (all members of a group normally share it).</field>
      <field type="uint16_t" name="traffic">Other aircraft in the last frame's view (from ADSB_VEHICLE).</field>
      <field type="uint32_t" name="frames">Frames computed so far.</field>
      <field type="uint32_t" name="late_frames">Frames computed without every member's telemetry or without the tick (wall-clock timeout).</field>
      <field type="uint32_t" name="compute_us" units="us">Wall time of the last frame's law evaluation and encoding.</field>
      <field type="uint32_t" name="compute_us_max" units="us">Largest compute_us so far.</field>
      <field type="uint16_t" name="rejected">Commands the members answered with a COMMAND_ACK other than ACCEPTED.</field>
      <extensions/>
      <field type="uint32_t" name="member_packets">Packets received from the members' autopilots on the controller's own links, so far.</field>
      <field type="uint32_t" name="member_packets_lost">Packets lost on those links so far, from gaps in their MAVLink sequence numbers.</field>
      <field type="uint32_t" name="safety_modified">Member commands the safety layer changed so far (a conflict was predicted within its horizon).</field>
      <field type="uint32_t" name="safety_infeasible">Member commands for which the safety layer found no admissible command so far (it flew the one with the largest margin).</field>
    </message>
  </messages>
</mavlink>
