"""Walking by latent trajectory optimisation: the plan of each window from the gait (plan.py), the loss terms
(terms.py), contact phases and anchors (contacts.py), contact-consistent decoding of a window (projection.py),
and the planner (planner.py)."""
