"""optsample.planning."""
