"""Command-line tools: the demo, accuracy, the benchmarks, the paper report and the other entry points.

* :mod:`.demo` - ``demo``: the node, a replayed walk and a listener, estimates against truth;
  :mod:`.demo_summary` its table, RMSE, coverage and plot;
* :mod:`.synth_cli` - ``synth_walk``: a synthetic walk of the model as a bag;
* :mod:`.build_cli` - ``build_library``: the gait library, resumable, locally or on a cluster;
* :mod:`.processes` - child processes of the tools and tests (environment, stopping, log tails);
* :mod:`.accuracy` - ``accuracy``: the estimator against truth on the evaluation set, beside the kinematic
  baseline;
* :mod:`.bench` - ``bench``: the benchmarks;
* :mod:`.report` - ``report``: a gait library against the paper's figures, tables and trends;
* :mod:`.trials` - ``import_walk`` and ``estimate``: a lab's own walks in, a study's estimates out.

May import every layer of the package, and rclpy; a subpackage may import another's modules
(:mod:`.demo_summary` uses :mod:`.accuracy.kinematic_baseline`).
"""
