<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS participant defaults of the processes cambada_motion's tools and tests start
     (cambada_motion.dds_env). Only discovery timing: a new participant announces itself
     every 50 ms for its first 2 s instead of 5 times in 0.5 s, so that processes started
     at nearly the same moment find each other at once. Transports stay as the rmw sets
     them (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profile">
  <participant profile_name="cambada_motion_discovery" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>40</count>
            <period><sec>0</sec><nanosec>50000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
