"""Planning in a learned latent space: activation maximisation (am.py), the heads it climbs (heads.py),
stabilisation (stabilise.py), contact-consistent decoding by differentiable leg IK (contact.py), the core's
kinematics and oracle as torch functions (kinematics.py, oracle_grad.py), and walking by latent trajectory
optimisation (walk/).

Algorithms here take objects and arrays (a model, a robot, an oracle, states); they open no file. Planning
imports neither the datasets (data/) nor the trainer (training/) nor the simulator (sim/)."""
