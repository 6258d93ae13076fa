"""The step path: one step's match fused into the intent, and what the result is worth.

* :mod:`.step_fusion` - :class:`~.step_fusion.StepFusion`, the step path's parts run in order per step;
* :mod:`.slice_choice` - the stiffness slice a step is matched against and measured by, its match carried to
  the wearer's stiffness estimate; :mod:`.slice_banks` - the templates of every stiffness slice for the
  wearer;
* :mod:`.filter` - the intent filter: the intent, CoM-bias and template-error states updated per step by
  the template match and the step's mean CoM velocity, the biases held as known by the gains and published;
* :mod:`.measures` - what the walker's steps teach beside the filter, each a forgetting mean: the templates'
  and the prefixes' error, the kinematics' noise, the legs' asymmetry, the intent's drift, the CoM's scale
  against the GRF impulse, the match's coupling to a vertical CoM offset, the wearer's leg stiffness;
* :mod:`.assessment` - the estimate's flags, confidence and settle verdict;
* :mod:`.estimate_fields` - the diagnostic fields published beside a verdict;
* :mod:`.provisional` - the provisional estimates about the step so far.

May import: numpy, scipy (:mod:`.measures.com_scale`'s Student-t and normal quantiles), :mod:`..actuation`,
:mod:`..matching`, :mod:`..segmentation`, the estimator's shared modules, :mod:`dualslip_ros.library`,
:mod:`dualslip_ros.model`, :mod:`dualslip_ros.errors`.
"""
