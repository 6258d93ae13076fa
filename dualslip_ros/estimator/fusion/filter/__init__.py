"""The intent filter, built of its parts.

* :mod:`.intent_filter` - :class:`~.intent_filter.IntentFilter`: which update a step gets (the template
  match, the mean velocity, a change of intent) and what is published;
* :mod:`.intent_state` - the Gaussian state ``(x, P, P_err)`` and its update algebra;
* :mod:`.gates` - the change gate, the kinematic gate, the kinematic jump and the step's fit;
* :mod:`.measurement_model` - the state's layout, both measurement models and a step's information;
* :mod:`.linalg2` - the 2 x 2 inverse and the Joseph form.

May import: numpy, the estimator's shared modules (:mod:`dualslip_ros.estimator.step_fit`),
:mod:`dualslip_ros.model`.
"""
