"""The measurement: one observed step against every gait of the library.

* :mod:`.template_bank` - :class:`~.template_bank.TemplateBank`, the step's features, the search over the
  grid and the refinement to a continuous ``(speed, slope)`` with its covariance;
* :mod:`.family_fit` - the match over the gait family's two unsampled directions and its member;
* :mod:`.step_prefix` - the features of the step so far, for a provisional match within a step;
* :mod:`._match_kernels`, :mod:`._search_kernels`, :mod:`._family_kernels` - their compiled inner loops
  (numba), private to this subpackage, and :mod:`.warm_up`, which compiles them before the first step.
"""
