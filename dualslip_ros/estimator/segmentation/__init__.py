"""What the estimator learns from: samples checked, contact events detected, steps cut.

* :mod:`.input_gate` - every sample validated (finite, plausible, in stamp order), the streams' staleness,
  and the input streams' names (``STREAMS``);
* :mod:`.gait_events` - a leg's contact on/off from the GRF normal to the ground, and the step window;
* :mod:`.segmenter` - both legs' events in time order and the steps and non-steps they close;
* :mod:`.sample_buffer` - the recent samples of each stream, sliceable by time, and the windows of them a
  step reads.

May import: numpy, the estimator's shared modules (:mod:`..config`), :mod:`dualslip_ros.errors`.
"""
