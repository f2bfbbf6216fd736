"""Policies: scripted baselines (heuristic, random) and the learned CGTL family."""
