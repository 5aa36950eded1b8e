"""Dynamic locomotion control, independent of any simulator: the centroidal MPC (mpc.py) and the swing legs'
footholds and trajectories (swing.py). The MuJoCo controller that uses them is latentctl.sim.locomotion."""
