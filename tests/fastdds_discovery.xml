<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS participant profile of the multi-process tests (conftest.py sets
     FASTRTPS_DEFAULT_PROFILES_FILE to this file unless the environment names one).

     With ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps gives each participant 127.0.0.1
     as its initial peer; a participant that starts while others run often learns of some of
     them only at their next periodic announcement, every 3 s by default: measured here, 0 to
     2.6 s from a node's start until the test's client saw its service. Announcing every
     0.25 s bounds that at ~0.25 s.

     A server answers a request only once it has matched the client's response reader, and
     rmw_fastrtps waits for that match for the response writer's max_blocking_time (Fast DDS's
     default: 100 ms), then drops the answer ("failed to send response (timeout): client will
     not receive response"). On a 2-core machine with two rigs busy, a calibration node
     matched a test's fresh client later than that once, and the test waited in vain for
     ~/start's answer. The default writer here waits up to 2 s (max_blocking_time also bounds
     a write waiting for room in a full history: this project's writers are KEEP_LAST).

     Nothing else changes: the lease (20 s), the transports and the localhost-only range stay
     as rmw_fastrtps sets them. -->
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
    <data_writer profile_name="fivebar_tests_writer" is_default_profile="true">
      <qos>
        <reliability>
          <max_blocking_time>
            <sec>2</sec>
            <nanosec>0</nanosec>
          </max_blocking_time>
        </reliability>
      </qos>
    </data_writer>
  </profiles>
</dds>
