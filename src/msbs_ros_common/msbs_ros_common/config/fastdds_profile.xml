<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default participant profile of every msbs process (msbs_ros_common.environment; set through
  FASTRTPS_DEFAULT_PROFILES_FILE unless the caller's environment names a profile file already).

  Participant lease 5 s (Fast DDS default: 20 s), announced every second (default: 3 s). A node
  that is killed does not say goodbye: its readers stay matched until its lease expires, and
  meanwhile every reliable writer keeps up to PUBLISHER_DEPTH (10000) unacknowledged messages
  for it; measured at 1 kHz in real time, plant and sensor then needed 75-80 % of a core each
  instead of 40-55 % until the reader was dropped (docs/reliability.md, finding R4).

  A participant that joins learns of those already running only from their periodic
  announcement (measured on a host whose only interface is the loopback, no multicast route),
  and every process start waits for that: the composed graph's plant publishes nothing before
  the recorder reads every topic. `python benchmarks/discovery_delay.py` (12 starts beside a
  running participant): match after a median 0.05 s, at most 0.72 s with this profile; a median
  1.21 s, at most 2.91 s with the benchmark's announcement option at 3 s (Fast DDS's default).

  Writers send a heartbeat every 100 ms (Fast DDS default: 3 s). A reliable reader acknowledges,
  and asks again for what it missed, only in answer to a heartbeat. A lockstep graph pauses
  (max_steps) and its writers go quiet: with the default period the last messages stayed
  unacknowledged for up to 3 s, so a node stopped at a pause waited out its whole flush
  (msbs_ros_common.node_main.FLUSH_TIMEOUT, 2 s) and exited with messages the recorder had
  not received yet. Measured with run_scenarios on two scenarios with resets: stopping the loop
  nodes took 2-3 s per stop with the default, 0.3-0.7 s with 100 ms, and no flush ran out.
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
  <data_writer profile_name="msbs_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
