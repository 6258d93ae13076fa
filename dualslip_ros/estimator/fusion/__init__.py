"""The step path: one step's match fused into the intent, and what the result is worth.

* :mod:`.step_fusion` - :class:`~.step_fusion.StepFusion`, the step path's parts run in order per step;
* :mod:`.slice_choice` - the stiffness slice a step is matched against and measured by, its match carried to
  the wearer's stiffness estimate;
* :mod:`.slice_banks` - the templates of every stiffness slice for the wearer;
* :mod:`.coupling` - how the step's match moves with a vertical CoM velocity offset;
* :mod:`.intent_filter` - the intent, CoM-bias and template-error states updated per step by the template
  match and the step's mean CoM velocity, the biases held as known by the gains and published; built of
  :mod:`.intent_state` (the Gaussian state and its update algebra), :mod:`.gates` (the change gate, the
  kinematic gate, the kinematic jump and the step's fit), :mod:`.measurement_model` (the state layout and
  both measurement models, the information of a step) and :mod:`.linalg2` (the 2 x 2 inverse, the Joseph
  form);
* :mod:`.online_measures` - the measures the walker's steps teach beside the filter: :mod:`.template_error`
  (the templates' and the prefixes' error, the kinematics' noise, the legs' asymmetry), :mod:`.intent_drift`
  (the intent's random walk), :mod:`.com_scale` (the CoM's horizontal scale against the GRF impulse), all
  forgetting means of :mod:`.running_mean`;
* :mod:`.stiffness_fit` - the wearer's leg stiffness state;
* :mod:`.assessment` - the estimate's flags, confidence and settle verdict;
* :mod:`.estimate_fields` - the diagnostic fields published beside a verdict;
* :mod:`.provisional` - the provisional estimates about the step so far.

May import: numpy, scipy (:mod:`.com_scale`'s Student-t and normal quantiles), :mod:`..actuation`,
:mod:`..matching`, :mod:`..segmentation`, the estimator's shared modules, :mod:`dualslip_ros.library`,
:mod:`dualslip_ros.model`, :mod:`dualslip_ros.errors`.
"""
