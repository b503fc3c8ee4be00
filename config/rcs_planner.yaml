# Parameters of rcs_planner_node (rcs_planner/parameters.py holds the specification), loaded with
#   --ros-args --params-file config/rcs_planner.yaml
# The `/**:` key applies them to the node under any name and namespace (a namespace changes the
# node's fully qualified name, so a plain `rcs_planner:` key would stop matching). Every value has
# the type of the parameter: write doubles with a decimal point.
#
# (ro) read-only: fixes the structure of the optimisation problem, set at start-up only.
# Everything else can be changed at run time (ros2 param set ...) and the next plan uses it.
/**:
  ros__parameters:
    autostart: true               # (ro) configure and activate at start-up; false: wait for lifecycle transitions
    frame_id: map                 # (ro) planning frame; other frames are rejected (no tf2)
    agent_model: unicycle         # (ro) unicycle | constant_speed
    max_speed: 1.0                # m/s, [0.01, 100]
    safe_distance: 1.0            # m, [0.01, 100]
    start: [0.0, 0.0]             # m, robot position while no odom has arrived; |x|, |y| <= 1e7
    goal_tolerance: 0.2           # m, goal reached (no more plans) within this distance; 0 never
    goal_heading: ignore          # ignore | respect: end the plan with the goal pose's yaw
    goal_heading_tolerance: 0.05  # rad, tolerance of a respected goal heading
    robot_frame_offsets: [""]     # (ro) 'frame x y yaw' per frame of odom/pose other than frame_id (no tf2)
    make_plan:
      publish: false              # also publish the plans made for ~/make_plan on plan
    risk:
      weight: 0.33                # penalty weight alpha, [0, 1000]; 0 is time-optimal
      mode: rcs                   # none | rcs | constraint_sensitivity | doc
      relevance: logistic_derivative  # logistic_derivative | gaussian | hat | logistic | cauchy | inverse_square
      constraint_power: 1.0       # (ro) lambda in r^lambda - d^lambda <= 0, [0.1, 10]
      time_budget: 0.0            # 0: use weight; F >= 1: the lowest-risk plan with t_f <= F x nominal
      max_collision_probability: 0.0  # 0: use weight; P in (0, 1): the fastest plan with P_c <= P
    intervals: 40                 # (ro) control intervals, [2, 400]
    substeps: 4                   # (ro) RK4 sub-steps per interval, [1, 20]
    multistart:
      max_starts: 4               # (ro) initial guesses of a cold plan, [1, 32]
    solver:
      max_time_s: 1.0             # (ro) wall-time limit of one solve, s
      codegen: true               # (ro) compile the solver's functions to C in the background (about 1 s)
    replan_rate_hz: 10.0          # Hz, highest planning rate, [0.01, 200]
    replan:
      settle_s: 0.005             # s, after a change, plan when no message came for this long, [0, 1]
      drift_tolerance: 0.5        # m, replan when the robot is this far from the plan, [0.001, 1000]
    obstacle_timeout_s: 2.0       # s, tracks without an update for this long are dropped
    default_velocity_variance: 0.05  # m^2/s^2, for messages with an all-zero velocity covariance
    max_obstacles: 20             # obstacle slots built at start-up; most obstacles per plan (the most relevant
                                  # are kept), [0, 64]; can be lowered at run time, not raised
    startup:
      wait_for_obstacles_s: 0.5   # s, the first plan waits this long for obstacle data
    workspace_radius_m: 1000.0    # m, a goal farther than this from the robot is refused
    max_travel_time_s: 3600.0     # s, a goal not reachable (and a plan not done) within this is refused
    max_future_s: 0.5             # s, estimates stamped further ahead of the node's clock are rejected
    max_obstacle_speed: 20.0      # m/s, faster estimates are rejected as implausible
    max_velocity_variance: 100.0  # m^2/s^2, larger velocity variances are rejected as implausible
    max_cloud_points: 10000       # a PointCloud2 with more points is rejected whole
    monte_carlo:
      samples: 1000               # samples of the collision probability of each plan; 0 skips it
      seed: 0

# The fake obstacle publisher (rcs_planner/fake_obstacles.py), for demonstrations and tests.
/**/fake_obstacle_publisher:
  ros__parameters:
    scenario: multi_n3.yaml       # a file, or a reference scenario in config/scenarios
    mode: odometry                # odometry | pointcloud
    rate_hz: 10.0
    seed: 0                       # seed of the true obstacle velocities
    nominal_only: false           # true: obstacles move with their nominal velocities
    publish_goal: true
    goal_period_s: 2.0
    publish_robot: true
    robot_frame_id: base_link
