"""optsample.robots."""
