"""Experiments: scenario grids, executors and a resumable result store."""
