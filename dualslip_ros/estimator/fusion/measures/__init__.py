"""What the walker's steps teach beside the filter, measured online.

* :mod:`.online_measures` - :class:`~.online_measures.OnlineMeasures`, the measures below held together;
* :mod:`.template_error` - the templates' and the prefixes' error, the kinematics' noise, the legs'
  asymmetry;
* :mod:`.intent_drift` - the intent's random walk per step;
* :mod:`.running_mean` - the forgetting mean each of them is;
* :mod:`.com_scale` - the CoM's horizontal scale against the GRF impulse;
* :mod:`.coupling` - how a step's match moves with a vertical CoM velocity offset;
* :mod:`.stiffness_fit` - the wearer's leg stiffness state.

May import: numpy, scipy (:mod:`.com_scale`), :mod:`dualslip_ros.estimator.matching`, the estimator's shared
modules, :mod:`dualslip_ros.library`, :mod:`dualslip_ros.model`.
"""
