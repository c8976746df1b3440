<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default participant profile of the CoSAM² graph (scripts/env.sh points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless it is set already).

  A participant announces itself to those it knows every leaseAnnouncement (Fast DDS's
  default: 3 s). When the first exchange between two starting processes does not complete,
  they match only at the next announcement: on this 2-core machine one process start in two
  matched 2-3 s late. Announcing every 0.5 s bounds that wait; the rest stays Fast DDS's
  default (transports, discovery range from ROS_AUTOMATIC_DISCOVERY_RANGE, a 20 s lease).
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
