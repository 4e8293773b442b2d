"""optsample.estimation."""
