"""agrefine_ros."""
