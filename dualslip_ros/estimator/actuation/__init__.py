"""The reference leg actuation of the matched gait.

* :mod:`.reference` - the matched gait's free length, its rate and the axial leg force of each leg, aligned
  to the observed gait events (Eqs 4, 9, 14, 15);
* :mod:`.transition` - which gait the actuation follows after a step (the estimate, on a change of intent
  the gait it followed, or none): never one the step's own mean CoM velocity refutes;
* :mod:`.lookup` - the followed gait's reference at a CoM stamp, given only while a gait is followed and
  every stream is live, each leg passing to a new gait at its own next contact event; the slices' gaits.

May import: numpy, :mod:`..matching` (the templates' threshold instants), :mod:`..segmentation` (the
contact events), the estimator's shared modules (:mod:`..step_fit`), :mod:`dualslip_ros.library`,
:mod:`dualslip_ros.model`.
"""
