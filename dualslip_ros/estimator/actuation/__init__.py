"""The reference leg actuation of the matched gait.

* :mod:`.reference` - the matched gait's free length, its rate and the axial leg force of each leg, aligned
  to the observed gait events (Eqs 4, 9, 14, 15);
* :mod:`.lookup` - the reference at a CoM stamp, given only while the estimate is settled and every stream
  is live.
"""
