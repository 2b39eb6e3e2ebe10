<?xml version="1.0" encoding="UTF-8" ?>
<!--
  A Fast DDS participant profile for the processes of a testbed that must find each other
  quickly: every participant re-announces itself every 0.5 s (Fast DDS's default: 3 s after
  five initial announcements 0.1 s apart).

  Why: a participant that starts after its peer is discovered by the peer at once, but it
  learns of the peer (and so matches the peer's topics) only at the peer's next periodic
  announcement. A predictor_node started while an IMU publisher runs therefore waits 0-3 s
  for its first measurement with the defaults; with this profile on the publisher's side,
  at most about 0.5 s. Use it for every process of the system (the node included: it is the
  peer of whatever starts after it):

    export FASTRTPS_DEFAULT_PROFILES_FILE=<share>/attitude_predictor/config/fastdds_discovery.xml

  The cost is a participant announcement (a few hundred bytes) every 0.5 s per participant;
  the lease duration (20 s) is unchanged. README, "The node at 1 kHz", item "Start-up",
  has the measurement.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="attitude_predictor_discovery" is_default_profile="true">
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
