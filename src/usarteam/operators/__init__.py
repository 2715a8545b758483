"""Operators: scripted and simulated operators acting through the console."""
