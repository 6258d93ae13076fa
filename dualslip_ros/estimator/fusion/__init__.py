"""Both measurements fused over steps, and what the result is worth.

* :mod:`.intent_filter` - the intent, CoM-bias and template-error states, updated per step by the template
  match and the step's mean CoM velocity;
* :mod:`.assessment` - the estimate's flags, confidence and settle verdict.
"""
