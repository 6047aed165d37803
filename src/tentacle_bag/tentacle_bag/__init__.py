"""tentacle_bag."""
