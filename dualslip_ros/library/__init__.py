"""The gait library: a grid over speed and slope of periodic gaits with their template trajectories.

* :mod:`.gait_library` - :class:`~.gait_library.GaitLibrary`, loading and saving the ``.npz`` file;
* :mod:`.library_format` - the file format's constants and its checks;
* :mod:`.grid` - the one interpolation over the library's grids (speed, slope and the family's members);
* :mod:`.family` - the gait family of a cell (:class:`~.family.GaitFamily`) and its continuation in step
  duration;
* :mod:`.family_measure` - the family's dimension and extent at sample cells (doc/gait_family.md);
* :mod:`.family_tangents` - the family's two directions the library does not sample, and the step
  features' derivatives along them;
* :mod:`.template_features` - the step features of one template (what the estimator compares);
* :mod:`.gait_members` - the library's gaits as members of the gait family
  (:class:`~.gait_members.GaitMembers`: one view with or without a family, interpolated between members);
* :mod:`.stiffness_set` - libraries of one model at several leg stiffnesses
  (:class:`~.stiffness_set.StiffnessSet`);
* :mod:`.spec` - what determines a library's numbers (:class:`~.spec.BuildSpec`);
* :mod:`.tasks` - the build's units of work, pure functions run in any worker;
* :mod:`.checkpoint` - per-speed checkpoints of a build;
* :mod:`.assemble` - checkpoints to a library, every gait re-simulated and checked;
* :mod:`.build` - building a library: the tasks on this process, a local pool or another executor;
* :mod:`.cluster` - the build's tasks on a Dask cluster (the optional ``distributed``).

May import: numpy, scipy, threadpoolctl, the optional ``distributed`` (:mod:`.cluster`),
:mod:`dualslip_ros.model`, :mod:`dualslip_ros.errors`. Never rclpy.
"""
