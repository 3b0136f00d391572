<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default participant profile of every msbs process (msbs_ros_common.environment; set through
  FASTRTPS_DEFAULT_PROFILES_FILE unless the caller's environment names a profile file already).

  Participant lease 5 s (Fast DDS default: 20 s), announced every 3 s (the default). A node
  that is killed does not say goodbye: its readers stay matched until its lease expires, and
  meanwhile every reliable writer keeps up to PUBLISHER_DEPTH (10000) unacknowledged messages
  for it; measured at 1 kHz in real time, plant and sensor then needed 75-80 % of a core each
  instead of 40-55 % until the reader was dropped (docs/reliability.md, finding R4). An
  announcement every second was tried first: the plant's RSS then jumped by 15.6 MB during a
  lockstep run, which failed test_short_run_through_the_graph_is_complete_finite_and_flat.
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
            <sec>3</sec>
            <nanosec>0</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
