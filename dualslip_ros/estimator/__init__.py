"""Walking-intent estimation against a gait library, in plain numpy.

:class:`~.intent_estimator.IntentEstimator` (:mod:`.intent_estimator`) is the facade fed sample by sample;
it drives four parts, each a subpackage, in the order a sample flows through them:

* :mod:`.segmentation` - the input gate, contact events from the GRF, the steps they close, sample buffers;
* :mod:`.matching` - a step's features against the library's templates (the template bank, its compiled
  kernels, the fit over the gait family's unsampled directions);
* :mod:`.fusion` - the intent filter over both measurements, and the assessment of what it estimates;
* :mod:`.actuation` - the matched gait's reference leg actuation and when it is given.

Shared by the parts: :mod:`.config` (settings, results, the stream names), :mod:`.scaling` (the wearer by
dynamic similarity), :mod:`.gait_members` (the library's gaits as members of the gait family). Beside them,
:mod:`.kinematic_baseline`, the model-free baseline every accuracy figure stands beside, and :mod:`.feed`,
recorded streams fed to the facade in stamp order (the offline tools' one feed loop).

May import: numpy, numba, :mod:`dualslip_ros.library`, :mod:`dualslip_ros.model`,
:mod:`dualslip_ros.errors`. Never rclpy.
"""
