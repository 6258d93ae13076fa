"""The measurement: one observed step against every gait of the library.

* :mod:`.template_bank` - :class:`~.template_bank.TemplateBank`, a step's (or the step so far's) features
  and its match: the observation, the search over the grid and the continuous ``(speed, slope)`` with its
  covariance; :class:`~.template_bank.LibraryTemplates`, the library's templates for a wearer, built once;
* :mod:`.observation` - the match's types: the observed step per candidate slope, the measurement;
* :mod:`.template_grid` - a bank's features over the grid and their model error (:func:`model_variance`);
* :mod:`.search_layout` - the grid search's layouts and the coarse-to-fine search;
* :mod:`.member_refinement` - the single-member refinement near the search's best node;
* :mod:`.family_fit` - the match over the gait family's two unsampled directions and its member;
* :mod:`.step_prefix` - the features of the step so far, for a provisional match within a step;
* :mod:`.stiffness_secant` - the match continued along the stiffness slices: a step's measurement of the
  wearer's stiffness;
* :mod:`._match_kernels`, :mod:`._search_kernels`, :mod:`._family_kernels` - their compiled inner loops
  (numba), private to this subpackage, and :mod:`.warm_up`, which compiles them before the first step.

May import: numpy, numba, :mod:`..segmentation`, the estimator's shared modules, :mod:`dualslip_ros.library`,
:mod:`dualslip_ros.errors`.
"""
