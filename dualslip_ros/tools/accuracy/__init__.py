"""``accuracy``: the estimator against truth on walks the library never held, beside model-free baselines.

* :mod:`.family` - other members of the gait family (and other walkers) solved with the scipy baseline;
* :mod:`.faults` - sensor faults and heel-strike transients applied to a clean walk;
* :mod:`.human` - walks built from measured human ground reaction forces;
* :mod:`.recipes` - which walks the evaluation set holds and how each is made (:class:`~.recipes.Recipe`);
* :mod:`.evaluation_set` - the fixed, seeded evaluation set built from them
  (:class:`~.evaluation_set.EvalWalk`);
* :mod:`.kinematic_baseline` - the model-free baseline every accuracy figure stands beside: the mean CoM
  velocity of each stride, touchdown to touchdown;
* :mod:`.methods` - the estimator, its GRF-only variant and the kinematic baseline run on one walk;
* :mod:`.metrics` - RMSE, bias, coverage, actuation share and the steps to follow a change;
* :mod:`.transitions` - around a walk's one change of intent: time to within tolerance, actuation and the
  held slope's error;
* :mod:`.plots` - estimate against truth per walk;
* :mod:`.cli` - the ``accuracy`` command.
"""
