"""tentacle_bringup."""
