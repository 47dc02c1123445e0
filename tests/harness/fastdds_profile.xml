<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the rclpy harness: conftest.py points FASTRTPS_DEFAULT_PROFILES_FILE
  here (unless it is already set) before rclpy creates a participant. rmw_fastrtps applies
  the ROS QoS (reliability, history depth, durability) on top of these defaults.

  Why: the harness records 1 kHz-of-simulated-time streams (odom, reference) that a
  lock-step flight produces at several kHz of wall time, and on 2 shared cores the
  Python side sometimes falls seconds behind. Two Fast DDS defaults then break the flow
  with the rustdds writers of the nodes (seen with rustdds 0.15.1 / Fast DDS 2.14):

  1. resource_limits.max_samples = 5000 whatever the history depth: with more than
     5000 samples not yet taken by Python, the reader refuses new ones and leaves them
     unacknowledged. The rustdds writer repairs them only slowly, its reliable window
     (8192 unacknowledged samples) fills, the lock-step loop crawls and the rclpy
     subscription eventually receives nothing more; with the window full the plant
     stops with `publish odom: WouldBlock`. Raised here above any flight's length.
  2. the OS default UDP receive buffer (208 KiB) overflows when Fast DDS's receive
     thread is descheduled (/proc/net/snmp RcvbufErrors); 4 MiB (rmem_max here; the
     kernel doubles it) removed the drops.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>harness_udp</transport_id>
        <type>UDPv4</type>
        <receiveBufferSize>4194304</receiveBufferSize>
        <sendBufferSize>1048576</sendBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="harness_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>harness_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_reader profile_name="harness_reader" is_default_profile="true">
      <topic>
        <resourceLimitsQos>
          <max_samples>100000</max_samples>
          <max_instances>10</max_instances>
          <max_samples_per_instance>100000</max_samples_per_instance>
          <allocated_samples>100</allocated_samples>
        </resourceLimitsQos>
      </topic>
    </data_reader>
  </profiles>
</dds>
