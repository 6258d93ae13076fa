"""The actuated planar dual-SLIP model of slope walking and its periodic gaits.

* :mod:`.dual_slip` - parameters, one step from mid-stance A to mid-stance B (Eqs 1-13), trajectories;
* :mod:`.ground_frame` - the world and ground frames of Fig. 1: a mean velocity's speed and slope;
* :mod:`._kernels` - the compiled RK4 integrator and event location behind it (numba);
* :mod:`.optimiser` - a periodic gait as the constrained optimisation of Table 1 and Eqs 14-16, and the
  passive seeds;
* :mod:`.gait_problem` - one solve's problem: the simulation per point and its Jacobian, the constraints;
* :mod:`.gait_projection` - the Gauss-Newton projections onto the constraints (the polish, the predictor);
* :mod:`.continuation` - passive seeds and the continuation over slope;
* :mod:`.baseline` - the same problem transcribed to scipy (solve_ivp + SLSQP), the benchmark's reference;
* :mod:`.similarity` - dynamic similarity: the wearer (:class:`~.similarity.WearerScaling`) and the factors
  that carry the model's gaits over to them (:class:`~.similarity.Similarity`).

May import: numpy, scipy, numba, :mod:`dualslip_ros.errors`. Never rclpy, nor any other layer.
"""
