"""Experiments: trials, metrics, sweeps, statistics and plots."""
