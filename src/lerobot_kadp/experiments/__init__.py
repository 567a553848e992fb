"""The comparison harness behind ``kadp-experiment``: recipes, the grid of runs, its report."""
