"""Team controllers: the mission loop, the operator console, baselines and the MAXQ controller."""
