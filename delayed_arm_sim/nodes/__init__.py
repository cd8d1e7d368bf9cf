"""The package's own nodes: plant, recorder, player."""
