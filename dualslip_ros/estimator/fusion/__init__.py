"""Both measurements fused over steps, and what the result is worth.

* :mod:`.intent_filter` - the intent, CoM-bias and template-error states, updated per step by the template
  match and the step's mean CoM velocity, the biases held as known by the gains and published;
* :mod:`.com_scale` - the CoM's horizontal scale measured against the GRF impulse, and when it is identified;
* :mod:`.template_error` - the templates' error, the kinematics' noise and the legs' asymmetry, online;
* :mod:`.assessment` - the estimate's flags, confidence and settle verdict;
* :mod:`.slice_banks` - the templates of every stiffness slice for the wearer;
* :mod:`.provisional` - the step so far's match taken at the predicted speed (provisional estimates).
"""
