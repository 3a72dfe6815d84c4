<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS default participant profile for vps_centroid: large images between processes
  on one machine.

  * SHM transport with a 32 MiB segment (a 1080p mono8 frame is 2 MiB, rgb8 6 MiB; the
    segment holds several in flight). Measured here: 2-6 ms median latency at 30 Hz for
    1080p, lossless to 400 Hz, against 17 ms and losses with the built-in transports.
  * UDPv4 restricted to 127.0.0.1 (interface whitelist): discovery and any non-SHM
    traffic stay on the loopback interface, so nothing leaves the machine even though a
    user profile replaces what ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST would configure.
  * useBuiltinTransports false: only the two transports above.

  Use:  export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix vps_centroid)/share/vps_centroid/config/fastdds_shm.xml
        (or the path of this file in the source tree); RMW_IMPLEMENTATION=rmw_fastrtps_cpp.
  On a robot whose camera driver publishes to other machines, drop the whitelist (or add
  the robot's interface address) - this profile is for single-machine pipelines.
  After kill -9, stale segments stay in /dev/shm: `fastdds shm clean`.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
    <transport_descriptors>
        <transport_descriptor>
            <transport_id>vps_shm</transport_id>
            <type>SHM</type>
            <segment_size>33554432</segment_size>
        </transport_descriptor>
        <transport_descriptor>
            <transport_id>vps_udp_loopback</transport_id>
            <type>UDPv4</type>
            <interfaceWhiteList>
                <address>127.0.0.1</address>
            </interfaceWhiteList>
        </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="vps_centroid_participant" is_default_profile="true">
        <rtps>
            <userTransports>
                <transport_id>vps_shm</transport_id>
                <transport_id>vps_udp_loopback</transport_id>
            </userTransports>
            <useBuiltinTransports>false</useBuiltinTransports>
        </rtps>
    </participant>
</profiles>
