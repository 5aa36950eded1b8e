"""Experiments: what composes planners, judges, models and the simulator into the results the docs report:
a walk tracked in MuJoCo (walk_sim.py), the closed loop (closed_loop.py), a pose held on terrain (stand.py),
Table I's ablations (ablations.py) and the whole pipeline with its report (pipeline.py)."""
