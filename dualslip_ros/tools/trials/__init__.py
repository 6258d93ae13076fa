"""A lab's own walks: its C3D or CSV recordings into bags, and the estimator over a study's trials.

* :mod:`.import_cli` - ``import_walk``: a C3D or CSV walk (:mod:`dualslip_ros.lab`) to a bag of the
  interface;
* :mod:`.walk_bag` - lab walks to bags, and bags back to the streams the estimator is fed;
* :mod:`.trial` - one trial: the estimator over a bag, a C3D or a CSV in process, its tables and plot;
* :mod:`.study` - every trial of a study, in this process, a local pool or on a Dask cluster, to one table;
* :mod:`.estimate_cli` - ``estimate``, the command over them.

May import every layer.
"""
