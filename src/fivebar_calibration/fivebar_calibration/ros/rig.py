"""The rig over ROS 2 as a run is given it: one link, its robot port and its sensor port."""

from __future__ import annotations

from rclpy.node import Node

from fivebar_calibration.ros.link import RosLink
from fivebar_calibration.ros.robot import RosRobot
from fivebar_calibration.ros.sensor import RosSensor


class RosRig:
    """``rig.ports.Rig`` over ROS: the robot and sensor ports on one ``RosLink``, which the
    node also uses to find the rig (``wait_for_services``) and wake a run's waits."""

    def __init__(self, link: RosLink) -> None:
        self.link = link
        self.robot = RosRobot(link)
        self.sensor = RosSensor(link)

    @property
    def corrected_pose_topic(self) -> str:
        return self.link.corrected_pose_topic

    def wait_for_services(self, timeout: float) -> str | None:
        """Wait until the driver's and sensor's services are up; what is missing."""
        return self.link.wait_for_services(timeout)

    def wake(self) -> None:
        """Wake a run's waits now (a cancel was requested)."""
        self.link.wake()

    def shutdown(self) -> None:
        self.link.shutdown()


def ros_rig(node: Node, driver: str, interferometer: str) -> RosRig:
    """The node's default rig: the driver and sensor of these names."""
    return RosRig(RosLink(node, driver, interferometer))
