"""Experiment pipeline: train, evaluate, sweep, report."""
