"""agrefine."""
