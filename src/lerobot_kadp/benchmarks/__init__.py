"""Benchmarks that print figures side by side with a reference measured in the same run."""
