"""Scripted experts that record demonstrations through the tasks' action interface."""
