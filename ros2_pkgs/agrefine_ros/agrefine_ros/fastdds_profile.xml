<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile shipped with agrefine_ros and loaded by every agrefine process
  (FASTRTPS_DEFAULT_PROFILES_FILE, set by agrefine_ros.rosenv).

  * Participants announce themselves every 250 ms instead of every 3 s, so a process
    that joins a running graph is matched in well under a second (measured < 0.7 s).
  * Writers send heartbeats every 100 ms, so lost samples are repaired quickly.

  It changes timing only; the network range stays whatever ROS_AUTOMATIC_DISCOVERY_RANGE
  says (LOCALHOST by default in agrefine).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="agrefine_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
  <participant profile_name="agrefine_fast_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>10</sec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
