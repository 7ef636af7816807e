"""What a person reads: the results folder of a run, its figure and its interactive page."""
