<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for dgn_ros (DESIGN.md §3). Used by dgn-launch and the tests by default
  (FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE).
  - A 32 MiB shared-memory segment so that 640x480 rgb8 + depth pairs go through SHM without
    stalls (the default 0.5 MiB segment made large samples fall back and stall for seconds).
  - UDPv4 beside it for peers on other hosts; builtin transports off so that only these two exist.
  - A 250 ms lease announcement so that late joiners are matched in a fraction of a second.
  Discovery stays on loopback when ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (tests set it).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>dgn_shm</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>dgn_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="dgn_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>dgn_shm</transport_id>
        <transport_id>dgn_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <leaseDuration>
            <sec>10</sec>
          </leaseDuration>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>250000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
