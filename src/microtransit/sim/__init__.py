"""Simulation engine: epochs, vehicles, events and the audit of a run."""
