"""Walking-intent estimation against a gait library, in plain numpy.

:class:`~.intent_estimator.IntentEstimator` (:mod:`.intent_estimator`) is the facade fed sample by sample;
it drives four parts, each a subpackage, in the order a sample flows through them:

* :mod:`.segmentation` - the input gate, contact events from the GRF, the steps they close, sample buffers;
* :mod:`.matching` - a step's features against the library's templates (the template bank, its search and
  refinements, the fit over the gait family's unsampled directions, the stiffness secant, their compiled
  kernels);
* :mod:`.actuation` - the matched gait's reference leg actuation and which gait it follows;
* :mod:`.fusion` - the step path: the intent filter over both measurements, the online measures, the
  stiffness slices' choice, the assessment of what it estimates, the provisional estimates.

Beside the facade: :mod:`.async_mode` (the asynchronous mode's held samples), :mod:`.step_worker` (its worker
thread) and :mod:`.step_process` (the step path in a child process); :mod:`.feed` (recorded streams fed to
the facade in stamp order, the offline tools' one feed loop).

Shared by the parts: :mod:`.config` (:class:`~.config.EstimatorConfig`, every tunable and why its value),
:mod:`.part_settings` (each part's settings made from it in library units), :mod:`.results` (the estimate and
the status), :mod:`.com_sources` (the CoM-source presets), :mod:`.stiffness_check` (the wearer/library
stiffness check and its message), :mod:`.step_fit` (how well an intent explains a step, read by fusion and
actuation); and from the lower layers :mod:`dualslip_ros.model.similarity` (the wearer by dynamic
similarity) and :mod:`dualslip_ros.library.gait_members` (the library's gaits as members of the family).

The import order inside the estimator, each importing only those before it (and itself): the shared modules
< :mod:`.segmentation` < :mod:`.matching` < :mod:`.actuation` < :mod:`.fusion` < the facade's modules
(``test/test_estimator_order.py`` holds it).

May import: numpy, scipy, numba, :mod:`dualslip_ros.library`, :mod:`dualslip_ros.model`,
:mod:`dualslip_ros.errors`. Never rclpy.
"""
