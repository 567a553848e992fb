"""Datasets: recording demonstrations, and the patch of LeRobot 0.6's dataset reader."""
