<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for camera-sized messages (FASTRTPS_DEFAULT_PROFILES_FILE=this file).
  With Fast DDS's defaults a best-effort reader gets nothing of a 1.2 MB rgb8 frame between
  processes: the default shared-memory segment is 512 KiB and the UDP fallback loses fragments.
  This profile gives shared memory a 16 MiB segment and keeps UDP for discovery and for peers on
  other hosts. UDP on every interface: for a UAV and a UGV on one network.
  Non-blocking UDP sends: a datagram that does not fit the socket's buffer is dropped (and
  repaired by reliability) instead of blocking the write. rclpy holds the GIL while it
  publishes, so a blocked write stalled the whole segmentation node (bench/bench_link.py,
  10 Mbit/s: 7-9 of 36 frames processed; with non-blocking sends 36 of 36). For a limited
  radio link use fastdds_link.xml.
  A 1 MiB UDP send buffer: a frame's grid and compact map (285 KB at 360x480) fit it, so a
  10 Mbit/s link to another host gets whole maps; with the OS's default 208 KiB the rest was
  dropped and repaired seconds later: 38 % of the plans on the UGV, now 96 % (bench_link.py
  --config defaults). Linux caps it at net.core.wmem_max (212992 on a stock Ubuntu; raise it
  with sysctl -w net.core.wmem_max=1048576 on the UAV).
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
        <transport_id>riskaware_udp</transport_id>
        <type>UDPv4</type>
        <sendBufferSize>1048576</sendBufferSize>
        <non_blocking_send>true</non_blocking_send>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="riskaware_nav_large_data" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>riskaware_shm_large</transport_id>
          <transport_id>riskaware_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
