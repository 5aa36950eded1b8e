"""Latent-space control: activation maximisation (am.py), stabilisation (stabilise.py), its physical judge
(judge.py), Table I (table.py), contact-consistent decoding (contact.py), and walking by latent trajectory optimisation
(walk.py) with differentiable core kinematics for torch (kinematics.py)."""
