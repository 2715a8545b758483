"""Worked examples of the MAXQ engine: Taxi (Dietterich 2000) and a two-agent clearing task."""
