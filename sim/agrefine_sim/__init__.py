"""agrefine_sim."""
