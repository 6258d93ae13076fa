"""What the estimator learns from: samples checked, contact events detected, steps cut.

* :mod:`.input_gate` - every sample validated (finite, plausible, in stamp order) and the streams'
  staleness;
* :mod:`.gait_events` - a leg's contact on/off from the GRF normal to the ground, and the step window;
* :mod:`.segmenter` - both legs' events in time order and the steps and non-steps they close;
* :mod:`.sample_buffer` - the recent samples of one stream, sliceable by time.
"""
