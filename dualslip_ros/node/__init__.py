"""``intent_node``: the ROS 2 shell that converts messages, calls the estimator and publishes.

* :mod:`.intent_node` - the node and its ``main``;
* :mod:`.conversions` - CDR decoding and encoding, message builders;
* :mod:`.params` - parameter descriptors and validation.

May import every layer but :mod:`dualslip_ros.tools`.
"""
