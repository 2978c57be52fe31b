# cambada_motion parameters: ros2 run cambada_motion <node> --ros-args --params-file <this>
# Wildcard node names so a namespace (-r __ns:=/robot2) picks up the same file.
# Units: REP 103 (m, rad, s). Every parameter is described in the README and by
# `ros2 param describe`.

/**:
  ros__parameters:
    # The robot description (cambada_motion/core/robot.py): every physical quantity of the
    # robot, once. Each node reads the ones it uses; tools (experiment, analyze,
    # fault_drill, benchmark) read this section too. Set your robot's values here.
    wheel_angles: [1.0471975511965976, 3.141592653589793, 5.235987755982989]  # 60,180,300 deg
    robot_radius: 0.2
    wheel_radius: 0.05
    max_wheel_speed: 44.0         # C, rad/s: 2.2 m/s at the rim
    max_linear_accel: 3.0         # a_max, m/s^2
    max_angular_speed: 4.0        # rad/s
    max_angular_accel: 10.0       # rad/s^2
    # From setpoints put on the bus to the wheels moving; hwcomm's own wait is not part of
    # it (README, "Where the delay lives").
    actuation_delay: 0.045
    sensing_delay: 0.12           # camera: 0.045 + 0.12 = the paper's 0.165 s
    motor_timeout: 0.2            # s without setpoints -> the motor boards stop the wheels
    motor_time_constant: 0.0      # s, the wheels' first-order lag behind their setpoints
    limiter_frame: world          # a_max over the floor (body: of the base_link velocity, as the paper)
    # Frame ids: frame_prefix is per robot and not set here (a node section would beat
    # -p); "" = from the namespace (/robot2 -> robot2/odom, robot2/base_link).

/**/agent:
  ros__parameters:
    publish_tf: false             # true: odom -> base_link on /tf from odom (fake_odometry does)
    tf_max_age: 1.0               # s; goals in other frames (map) through /tf and /tf_static
    pose_filter_model_error: 0.001      # m/frame: with odom covariance, fuse camera and prediction
    pose_filter_model_error_yaw: 0.0005 # rad/frame
    delay_estimation: adapt       # off | monitor | adapt: the delay, motor lag and traction measured while driving
    delay_window: 10.0            # s of odom and executed commands per estimate
    delay_adapt_rate: 0.005       # s/s: adapt changes the delay in use at most this fast
    delay_adapt_significance: 4.0 # standard errors: the description's delay holds until an estimate differs by more
    adapt_below_speed: 0.0        # m/s: adapt waits for the base to be this slow (0: at any speed)
    control_trigger: odom         # a command per camera frame; timer = every control_period
    control_period: 0.04          # 25 Hz, the camera rate
    use_predictor: true
    use_odom_stamps: true
    strategy: pid                 # or rotate_first, time_optimal (predictive: old name of pid)
    plan_output: plan             # time_optimal: the whole plan on motion_plan, or cmd_vel
    plan_horizon: 0.6             # time_optimal + plan: s of the plan per message (bridges late cycles)
    plan_optimizer: ipopt         # time_optimal + plan: refine each plan with IPOPT (casadi), or off
    plan_optimizer_lead: 0.25     # s: the optimum takes over this long after the plan it refines
    plan_return_speed: 0.0        # m/s: a plan from off the line comes back to it this fast across (0: off)
    plan_line_weight: 1000.0      # s/m^2: the optimum's path nearest the line among those of about its time
    plan_decel_fraction: 0.8      # time_optimal + cmd_vel: slow down at 0.8 of the limits
    plan_terminal_gain: 8.0       # time_optimal + cmd_vel: 1/s, speed <= gain * distance
    plan_lookahead: 2.0           # time_optimal + cmd_vel: command the plan 2 cycles ahead
    rotate_first_tolerance: 0.035
    linear_kp: 4.0
    linear_ki: 0.0
    linear_kd: 0.0
    linear_integral_limit: 0.2
    angular_kp: 6.0
    angular_ki: 0.0
    angular_kd: 0.0
    angular_integral_limit: 0.5
    max_speed: 0.0                # 0 = the rim speed C * wheel_radius
    approach_decel_fraction: 0.8  # braking curves at 0.8 of a_max and max_angular_accel
    constant_angular_speed: 0.0   # nonzero: Fig. 9, rotate constantly while moving
    cmd_vel_stamped: false        # true: TwistStamped on cmd_vel (set hwcomm's alike)
    odom_timeout: 0.5             # s: steer on the prediction through a dropout, then zero
    feedback_timeout: 0.5         # s without cmd_vel_executed -> hwcomm down, clean buffer
    max_goal_distance: 100.0      # m; further goals are refused
    max_coordinate: 10000.0       # m; odom beyond is refused
    max_cmd_linear_speed: 10.0    # m/s; faster cmd_vel_executed is refused
    max_cmd_angular_speed: 50.0   # rad/s
    goal_tolerance_xy: 0.02
    goal_tolerance_yaw: 0.035
    hold_goal: false              # after arrival: false = go quiet on cmd_vel (teleop may drive)

/**/hwcomm:
  ros__parameters:
    autostart: true               # lifecycle: configure + activate at start (false: wait)
    cycle_period: 0.01
    cycle_on_cmd: true            # also a cycle at once on a fresh cmd_vel (<= 2 frames/period)
    limiter: direction_priority   # or classic
    chord_arc: true
    saturation_scaling: true
    cmd_timeout: 0.5              # s without cmd_vel -> brake to zero through the limiter
    teleop_timeout: 0.5           # s a cmd_vel_teleop twist drives before cmd_vel / motion_plan
    max_cmd_linear_speed: 10.0    # m/s; faster cmd_vel is absurd and refused
    max_cmd_angular_speed: 50.0   # rad/s
    cmd_vel_stamped: false        # true: take TwistStamped (Nav2 enable_stamped_cmd_vel)
    # The bus is per robot and not set here, so that -p wins (a section like this one
    # beats -p): can_interface (default virtual; socketcan on a robot), can_channel
    # (cambada_motion; can0), can_bitrate (500000), can_log_file ("" = off). Give them
    # with -p can_interface:=socketcan -p can_channel:=can0, or in a robot params file.
    # thread_priority (default 50: SCHED_FIFO, as ros2_control; 0 = the normal scheduler)
    # is per computer too: -p thread_priority:=0 where the user may not use SCHED_FIFO.
    # (The agent and fake_odometry have middleware_priority, default 1: SCHED_FIFO for
    # their Fast DDS threads only; -p middleware_priority:=0 likewise. The agent's
    # control_priority, default 40: SCHED_FIFO for its executor thread; -p
    # control_priority:=0 likewise; fake_odometry's simulation_priority, default 45, the
    # same for the simulated robot's.)
    can_dbc: ""                   # "" = share/cambada_motion/config/cambada_wheels.dbc
    can_send_timeout: 0.005       # s per send, in the writer thread (never the cycle)
    can_reopen_after: 10          # consecutive failed sends -> close and reopen the bus

/**/fake_odometry:
  ros__parameters:
    publish_tf: true              # odom -> base_link on /tf with each odom message
    camera_rate: 25.0
    ground_truth_rate: 100.0
    stamp_mode: capture
    traction_limit: 0.0
    sim_step: 0.001
    initial_x: 0.0
    initial_y: 0.0
    initial_yaw: 0.0
    noise_xy_std: 0.0
    noise_yaw_std: 0.0
    noise_seed: 0
    dropout_rate: 0.0             # camera dropouts per second (0 = none)
    dropout_min_duration: 0.1     # s
    dropout_max_duration: 0.4     # s
