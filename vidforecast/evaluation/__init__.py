"""Held-out evaluation: the SMPL protocol, the Human3.6M protocols, baselines and their tables."""
