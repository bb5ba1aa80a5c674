"""The DGN algorithms as plain Python: no rclpy import anywhere under this package."""
