"""``report``: what a gait library says about slope walking, against the paper (doc/report.md).

* :mod:`.regressions` - the paper's Tables 2-5 recomputed from a library and compared with the paper's;
* :mod:`.trends` - the Results section's gait trends, the feasible slope range per speed, the family's
  spread;
* :mod:`.checks` - the trends judged against the paper and human data;
* :mod:`.render` - the CSV and Markdown files;
* :mod:`.plots` - the figures (matplotlib, Agg);
* :mod:`.cli` - the ``report`` command, which writes them all.

May import :mod:`dualslip_ros.library`, :mod:`dualslip_ros.model` and :mod:`dualslip_ros.errors`; no ROS.
"""
