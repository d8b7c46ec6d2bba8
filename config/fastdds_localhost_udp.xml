<?xml version="1.0" encoding="UTF-8"?>
<!--
  DDS on this machine only, over UDP loopback, without Fast DDS's shared-memory transport
  (geo_dmp_ros/dds_env.py says why). Loaded through FASTRTPS_DEFAULT_PROFILES_FILE with
  ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT (scripts/env.sh does both unless either is set):
  rmw_fastrtps then takes the participant from this default profile.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp_localhost</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
        <!-- participants per domain reachable by unicast discovery (rmw's LOCALHOST uses 32) -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="geo_dmp_localhost_udp" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports><transport_id>udp_localhost</transport_id></userTransports>
        <builtin>
          <!-- a unicast metatraffic locator and no multicast one: discovery by the peers below -->
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
