"""optsample.world."""
