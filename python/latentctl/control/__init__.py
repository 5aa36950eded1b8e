"""Latent-space control: activation maximisation (am.py), stabilisation (stabilise.py), its physical judge
(judge.py), Table I (table.py) and the ablations (ablations.py)."""
