"""QoS profiles of the fivebar topics, defined once (REP-2003 habits).

* interferometer samples: ``qos_profile_sensor_data`` (best effort, keep last 5);
* joint states and poses: reliable, keep last 10 (as joint_state_broadcaster);
* latched things (a calibration result, driver status): reliable, transient local, depth 1.
"""

from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data,
)

SENSOR = qos_profile_sensor_data
STATE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
COMMAND = STATE
LATCHED = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
# A subscriber that needs only the newest state (e.g. waiting for arrival): keep last 1, so a
# busy executor never works through a backlog of stale joint states.
LATEST_STATE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
