"""rclpy helpers the nodes share: parameter declaration, the high-rate feed."""
