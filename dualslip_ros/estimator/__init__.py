"""Walking-intent estimation against a gait library, in plain numpy.

* :mod:`.gait_events` - contact detection and gait events from the GRF;
* :mod:`.matching` and :mod:`._match_kernels` - a step's features against the library's templates;
* :mod:`.family_fit` - the match over the gait family's unsampled directions;
* :mod:`.scaling` - wearer scaling by dynamic similarity;
* :mod:`.intent_estimator` - :class:`~.intent_estimator.IntentEstimator`, the facade fed sample by sample;
* :mod:`.actuation` - the matched gait's reference leg actuation;
* :mod:`.sample_buffer` - fixed-size sample buffers.

May import: numpy, numba, :mod:`dualslip_ros.library`, :mod:`dualslip_ros.model`,
:mod:`dualslip_ros.errors`. Never rclpy.
"""
