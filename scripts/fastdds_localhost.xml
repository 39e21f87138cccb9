<?xml version="1.0" encoding="UTF-8"?>
<!--
  The bench's Fast DDS profile for discovery limited to this machine (scripts/_activate.sh and
  tests/conftest.py select it when ROS_AUTOMATIC_DISCOVERY_RANGE is LOCALHOST; docs/ros-setup.md).

  Why a profile: with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps (Jazzy) only stops
  multicast discovery and adds 127.0.0.1 as initial peer; it also adds a UDPv4 transport on every
  interface, so each node still has UDP sockets bound to 0.0.0.0 and to the machine's network
  address. This profile is the whole configuration instead (the scripts then set the range to
  SYSTEM_DEFAULT, so rmw leaves it as it is):
    - UDPv4 only on the loopback interface (interfaceWhiteList 127.0.0.1), plus shared memory
      (what rmw's LOCALHOST setting uses too: same-machine data does not go through UDP);
    - no multicast: the discovery (metatraffic) locator is 127.0.0.1 unicast, with its port from
      the RTPS well-known port formula (domain id, participant id);
    - discovery by initial peers on 127.0.0.1, participant ids 0..31 (maxInitialPeersRange, as rmw
      sets it for LOCALHOST): up to 32 ROS processes per domain on this machine.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>torsion_udp_loopback</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>torsion_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="torsion_localhost" is_default_profile="true">
      <rtps>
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
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>torsion_udp_loopback</transport_id>
          <transport_id>torsion_shm</transport_id>
        </userTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
