"""subsume on ROS 2 (the ``ros2`` extra): a backend whose robot is a set of ROS 2 topics, the
topic and message mapping, what subsume tells ROS, and the simulator as a ROS 2 robot
(``subsume ros2-sim``). See docs/ros2.md. rclpy is imported only when a node starts."""
