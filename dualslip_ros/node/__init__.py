"""``intent_node``: the ROS 2 shell that converts messages, calls the estimator and publishes.

* :mod:`.intent_node` - the node (:class:`~.intent_node.IntentNode`) and its ``main``;
* :mod:`.spin` - the process around it: executor, signals, exit codes;
* :mod:`.params` - parameter descriptors, validation and the settings they make;
* :mod:`.conversions` - CDR decoding and encoding, message builders, the actuation guard;
* :mod:`.outputs` - the four publishers and what they carry;
* :mod:`.diagnostics` - the content of the ``diagnostics`` status (a pure function);
* :mod:`.stream_monitor` - the input streams' staleness by arrival;
* :mod:`.problems` - the node's problem counters and throttled warnings;
* :mod:`.node_cost` - the node's own callback cost and intent latency per diagnostics period.

May import every layer but :mod:`dualslip_ros.tools`.
"""
