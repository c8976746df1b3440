<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default participant profile of the CoSAM² graph (scripts/env.sh points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless it is set already).

  A participant announces itself to those it knows every leaseAnnouncement (Fast DDS's
  default: 3 s). With that default, the second process a test graph starts (the simulator)
  was matched to the test's participant 2.9 s after its start in 8 of 8 runs on a 2-core
  machine, one announcement period; with 0.5 s, 0.6-1.0 s (docs/benchmarks.md). The rest
  stays Fast DDS's and ROS 2's: transports, the discovery range (ROS_AUTOMATIC_DISCOVERY_RANGE,
  ROS_STATIC_PEERS), the 20 s lease.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="cosam_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
