<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS participant profile of the multi-process tests (conftest.py sets
     FASTRTPS_DEFAULT_PROFILES_FILE to this file unless the environment names one).

     With ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps gives each participant 127.0.0.1
     as its initial peer; a participant that starts while others run often learns of some of
     them only at their next periodic announcement, every 3 s by default: measured here, 0 to
     2.6 s from a node's start until the test's client saw its service. Announcing every
     0.25 s bounds that at ~0.25 s. Only the announcement period changes: the lease (20 s),
     the transports and the localhost-only range stay as rmw_fastrtps sets them. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="fivebar_tests" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>250000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
