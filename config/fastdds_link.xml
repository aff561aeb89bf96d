<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for a UAV and a UGV on two hosts joined by a limited radio link
  (README, "Two robots over a radio link"). In every process of both hosts:
    export FASTRTPS_DEFAULT_PROFILES_FILE=<this file>
  The nodes set RMW_FASTRTPS_PUBLICATION_MODE=AUTO themselves (unless it is set), so that the
  flow controller below may make the maps' writers asynchronous.
  Verified over a rate-limited veth pair between two network namespaces by
  test/nodes/test_link.py and bench/bench_link.py (figures in BENCHMARKS.md).

  - Shared memory (16 MiB segments) between the processes of one host, UDPv4 between hosts.
  - UDP datagrams of at most 1400 bytes: a larger one is cut into IP fragments, and a radio that
    loses one fragment loses the whole datagram. Non-blocking sends: a datagram that does not
    fit the socket's buffer is dropped (and repaired) instead of blocking the write, which
    would stall the whole segmentation node (rclpy holds the GIL while publishing).
  - The two maps that cross the link (/risk_costmap and /risk_costmap/compact) are written
    asynchronously through one flow controller that paces them below the radio's rate:
    2800 bytes per 14 ms = 1.6 Mbit/s, for a 2 Mbit/s radio. Set it to about 80 % of your link,
    keeping max_bytes_per_period a multiple of the 1400-byte datagram: a period sends whole
    datagrams only, and one that does not fit the rest of the period's bytes waits for the next
    period (Fast DDS 2.14, RTPSMessageGroup::add_data_frag). 2000 bytes per 10 ms sent one
    datagram per period: 1.12 Mbit/s measured, not 1.6 (bench/bench_link.py, BENCHMARKS.md).
    For a 0.5 Mbit/s radio: 1400 bytes per 28 ms = 0.4 Mbit/s.
    Unpaced, a map's burst of datagrams overflowed the radio's queue (measured: tbf at 2 Mbit/s
    dropped 2,100-2,900 packets in 5 s), and the repairs that followed took the whole link.
    The compact map (the planner's) goes before the grid (HIGH_PRIORITY scheduler, priority
    -1 against 1): plan p90 430-480 ms → 280-300 ms at 2 Mbit/s in bench_link. Other writers
    (the full map for local consumers, diagnostics, ...) stay synchronous.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>riskaware_shm_large</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>riskaware_udp_link</transport_id>
        <type>UDPv4</type>
        <maxMessageSize>1400</maxMessageSize>
        <non_blocking_send>true</non_blocking_send>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="riskaware_nav_link" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>riskaware_shm_large</transport_id>
          <transport_id>riskaware_udp_link</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <flow_controller_descriptor_list>
          <flow_controller_descriptor>
            <name>riskaware_link</name>
            <scheduler>HIGH_PRIORITY</scheduler>
            <max_bytes_per_period>2800</max_bytes_per_period>
            <period_ms>14</period_ms>
          </flow_controller_descriptor>
        </flow_controller_descriptor_list>
      </rtps>
    </participant>
    <!-- rmw_fastrtps applies a data_writer profile named after the ROS topic. -->
    <data_writer profile_name="/risk_costmap">
      <qos>
        <publishMode>
          <kind>ASYNCHRONOUS</kind>
          <flow_controller_name>riskaware_link</flow_controller_name>
        </publishMode>
      </qos>
      <propertiesPolicy>
        <properties>
          <property>
            <name>fastdds.sfc.priority</name>
            <value>1</value>
          </property>
        </properties>
      </propertiesPolicy>
    </data_writer>
    <data_writer profile_name="/risk_costmap/compact">
      <qos>
        <publishMode>
          <kind>ASYNCHRONOUS</kind>
          <flow_controller_name>riskaware_link</flow_controller_name>
        </publishMode>
      </qos>
      <propertiesPolicy>
        <properties>
          <property>
            <name>fastdds.sfc.priority</name>
            <value>-1</value>
          </property>
        </properties>
      </propertiesPolicy>
    </data_writer>
  </profiles>
</dds>
