# Parameters of intent_node with their defaults: every entry of NODE_PARAMETERS in
# dualslip_ros/node/params.py, in its order (test/test_params_launch.py keeps the two equal).
#   intent_node --ros-args --params-file config/intent_node.yaml
#   ros2 launch dualslip_ros intent_node.launch.py params_file:=<a copy of this file>
# "/**" applies the values to the node whatever its name and namespace. Doubles are written with a
# decimal point (70.0, not 70): ROS types 70 as an integer, which the node refuses for a double.
# An out-of-range value stops the node at start with one line naming the parameter and its range.
/**:
  ros__parameters:
    # gait library .npz file (one leg stiffness), or a directory of stiffness slices; empty = the
    # embedded set (the default library and its slices, k L/(m g) 16-36)
    # type string
    library: ""

    # wearer's body mass
    # type double, unit kg, range [20, 250] kg
    body_mass: 80.0

    # wearer's leg length (hip joint to ground, standing)
    # type double, unit m, range [0.4, 1.5] m
    leg_length: 1.0

    # wearer's leg spring stiffness, if known: a prior of the estimate (20 % sd); 0: unset, the
    # estimator finds it from the steps
    # type double, unit N/m, range 0 (unset) or [1000, 200000] N/m
    leg_stiffness: 0.0

    # frame_id the inputs must carry and the intent is published in
    # type string
    world_frame: "odom"

    # GRF normal to the ground above which a foot is in contact
    # type double, unit N, range [1, 1000] N
    contact_threshold: 60.0

    # an input stream silent for longer than this withholds actuation
    # type double, unit s, range [0.01, 5] s
    stale_timeout: 0.25

    # what estimates the com input: motion_capture (drift-free), imu (vertical offset and horizontal scale
    # possible), odometry (horizontal scale possible); sets com_offset_sd and com_scale_sd
    # type string
    com_source: "imu"

    # expected vertical offset of the CoM velocity; -1: com_source's (imu 0.02, else 0); widens the
    # published slope sd by about offset / speed, never moves the estimate
    # type double, unit m/s, range -1 or [0, 0.5] m/s
    com_offset_sd: -1.0

    # expected relative scale error of the CoM's horizontal velocity; -1: com_source's (imu, odometry
    # 0.02, motion_capture 0); 0 turns off its measurement against the GRF impulse
    # type double, no unit, range -1 or [0, 0.5]
    com_scale_sd: -1.0

    # period of the diagnostics message
    # type double, unit s, range [0.1, 10] s
    diagnostics_period: 1.0

    # publish actuation/preview (next step's free-length schedule)
    # type bool
    publish_preview: true

    # publish a provisional intent estimate within each step, at leg B's mid-stance; the actuation
    # follows the whole steps' estimates alone
    # type bool
    provisional_estimates: true
