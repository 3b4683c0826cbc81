<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS 2.14 profile for hrp2_suspension: keep ALL DDS traffic on this host.
  Rationale: tests and demos run many ROS 2 processes in parallel (CI, dev
  machines on shared LANs). The default Fast DDS setup multicasts SPDP
  discovery on every interface, which leaks packets onto the network and lets
  unrelated hosts with the same ROS_DOMAIN_ID cross-talk. Here the builtin
  transports are disabled and replaced by a UDPv4 transport whitelisted to
  127.0.0.1 plus shared memory; discovery uses unicast 127.0.0.1 locators and
  initial peers only (no multicast), so nothing ever leaves the loopback.
  Select it with FASTRTPS_DEFAULT_PROFILES_FILE=<path>/fastdds_loopback.xml
  and RMW_IMPLEMENTATION=rmw_fastrtps_cpp.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>hrp2_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <!-- unicast discovery reaches participant ids 0..N-1 only (default N = 4): a graph of
           five nodes plus tools needs more, or its later participants never meet -->
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>hrp2_shm</transport_id>
      <type>SHM</type>
      <!-- a reader that its machine deschedules takes nothing from its port meanwhile: a full
           port drops what comes (the default 512 messages hold ~75 ms of this graph's traffic),
           and a reliable sample dropped there comes again only with the next heartbeat -->
      <segment_size>4194304</segment_size>
      <port_queue_capacity>4096</port_queue_capacity>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="hrp2_loopback_participant" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>hrp2_udp_loopback</transport_id>
        <transport_id>hrp2_shm</transport_id>
      </userTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>

  <!-- reliable writers announce what they sent every 50 ms (Fast DDS default: 3 s), so a
       dropped sample is repaired within about that, not seconds later -->
  <data_writer profile_name="hrp2_loopback_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
