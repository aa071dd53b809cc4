<?xml version="1.0" encoding="UTF-8"?>
<!-- The ROS tests' Fast DDS profile (tests/conftest.py): a participant announces itself every
     0.2 s instead of every 3 s after its first half second, so a node started later than that is
     matched within a fraction of a second rather than up to 3 s later. Only discovery's timing
     changes; rmw_fastrtps still applies ROS_AUTOMATIC_DISCOVERY_RANGE (LOCALHOST) on top. -->
<profiles xmlns="http://www.eprosima.com">
  <participant profile_name="marsnav_tests" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>200000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
