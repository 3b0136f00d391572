<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default participant profile of every msbs process (msbs_core.environment; set through
  FASTRTPS_DEFAULT_PROFILES_FILE unless the caller's environment names a profile file already).

  Participant lease 5 s (Fast DDS default: 20 s), announced every second (default: 3 s). A node
  that is killed does not say goodbye: its readers stay matched until its lease expires, and
  meanwhile every reliable writer keeps up to PUBLISHER_DEPTH (10000) unacknowledged messages
  for it; measured at 1 kHz in real time, plant and sensor then needed 75-80 % of a core each
  instead of 40-55 % until the reader was dropped (docs/reliability.md, finding R4).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="msbs_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration>
            <sec>5</sec>
            <nanosec>0</nanosec>
          </leaseDuration>
          <leaseAnnouncement>
            <sec>1</sec>
            <nanosec>0</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
