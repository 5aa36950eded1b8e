"""Timing harnesses behind `latentctl bench` and the report: the learned oracle beside the analytical one
(oracles.py), the core's solvers beside maintained ones and a public peer (solvers.py)."""
