"""Test peer: serves PlanPath, DescribeGoalImage, LoadEpisode and NavigateToImage in its own
process, answering with values derived from each request so that the client can check that
every field crossed the process boundary in both directions."""

from __future__ import annotations

import time

import rclpy
from rclpy.action import ActionServer
from rclpy.node import Node


class InterfaceServer(Node):
    def __init__(self):
        super().__init__("interface_server")
        from dgn_interfaces.action import NavigateToImage
        from dgn_interfaces.srv import DescribeGoalImage, LoadEpisode, PlanPath

        self.create_service(PlanPath, "plan_path", self.plan)
        self.create_service(DescribeGoalImage, "describe_goal_image", self.describe)
        self.create_service(LoadEpisode, "load_episode", self.load)
        self.action = ActionServer(self, NavigateToImage, "navigate_to_image", self.navigate)
        self.get_logger().info("interface server ready")

    def plan(self, req, res):
        from geometry_msgs.msg import PoseStamped

        res.success = True
        res.message = f"{req.start.header.frame_id}->{req.goal.header.frame_id}"
        res.path.header = req.goal.header
        for k in range(3):
            p = PoseStamped()
            p.header = req.goal.header
            p.pose.position.x = req.start.pose.position.x + k * (
                req.goal.pose.position.x - req.start.pose.position.x) / 2
            res.path.poses.append(p)
        res.length = float(req.goal_tolerance) + 1.0
        res.actions = ["RotateLeft", "MoveAhead", "Done"]
        return res

    def describe(self, req, res):
        res.success = True
        res.message = f"{req.image.encoding}:{req.image.width}x{req.image.height}:{len(req.image.data)}"
        res.category = req.camera_info.distortion_model or "none"
        res.score = float(req.camera_info.k[0])
        res.bbox = [0.0, 1.0, float(req.image.width), float(req.image.height)]
        res.keypoints = [float(b) for b in req.image.data[:4]]
        res.descriptors = [float(b) / 2 for b in req.depth.data[:6]]
        res.descriptor_size = 3
        res.appearance = [float(req.image.height), 0.5]
        res.surround = [float(req.image.width)]
        return res

    def load(self, req, res):
        res.success = req.episode_index != 99
        res.message = "ok" if res.success else f"no episode 99 in {req.episodes_file}"
        res.goal_image.encoding = "rgb8"
        res.goal_image.width, res.goal_image.height, res.goal_image.step = 2, 1, 6
        res.goal_image.data = bytes(range(6))
        res.goal_camera_info.k = [1.0] * 9
        res.start_pose.header.frame_id = "map"
        res.start_pose.pose.position.x = float(req.episode_index)
        res.shortest_path_length = 4.25
        return res

    def navigate(self, handle):
        from dgn_interfaces.action import NavigateToImage

        goal = handle.request
        # Feedback is a volatile topic: wait until both feedback subscriptions of the client
        # process (its ActionClient's and the test's recorder) are discovered, or the first
        # messages can go out before they are matched.
        deadline = time.monotonic() + 10.0
        while (self.count_subscribers("navigate_to_image/_action/feedback") < 2
               and time.monotonic() < deadline):
            time.sleep(0.02)
        for step in range(1, 4):
            fb = NavigateToImage.Feedback(step=step, state="exploring",
                                          current_subtarget_id=10 + step,
                                          current_subtarget_category="Bed")
            fb.current_subtarget_position.x = float(step)
            handle.publish_feedback(fb)
        handle.succeed()
        return NavigateToImage.Result(success=True, steps=goal.max_steps + 3,
                                      path_length=float(goal.goal_image.width),
                                      message=goal.goal_image.encoding)


def main():
    rclpy.init()
    node = InterfaceServer()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    main()
