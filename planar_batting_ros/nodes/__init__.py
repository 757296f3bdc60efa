"""The rclpy nodes: one module per node; each converts messages <-> core objects."""
