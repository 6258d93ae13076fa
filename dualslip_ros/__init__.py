"""dualslip_ros: walking-intent estimation with the actuated planar dual-SLIP model of slope walking.

Science modules (no ROS): :mod:`.model` (Eqs 1-13), :mod:`.optimiser` (Table 1, Eqs 14-16),
:mod:`.continuation`, :mod:`.build`, :mod:`.library`, :mod:`.estimator`. ROS shells: :mod:`.intent_node`,
:mod:`.replay`, :mod:`.record`.
"""

__version__ = "0.1.0"
