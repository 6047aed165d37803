"""tentacle_controller."""
