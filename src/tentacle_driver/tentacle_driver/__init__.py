"""tentacle_driver."""
