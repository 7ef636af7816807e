"""Plants: what the simulator flies. None of them imports the controller."""
