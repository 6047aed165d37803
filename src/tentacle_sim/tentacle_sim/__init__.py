"""tentacle_sim."""
