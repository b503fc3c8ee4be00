# Parameters of rcs_planner_node and fake_obstacle_publisher, generated from their one specification
# (rcs_planner/ros/parameters.py) by: python -m rcs_planner.ros.parameters --yaml
# Loaded with --ros-args --params-file config/rcs_planner.yaml. The `/**:` key applies the planner's
# parameters to the node under any name and namespace. Every value has the type of the parameter:
# write doubles with a decimal point. (ro): read-only, set at start-up only; the others can be
# changed at run time (ros2 param set ...) and the next plan uses them.
/**:
  ros__parameters:
    autostart: true  # (ro): configure and activate at start-up; false: wait for the lifecycle transitions
    frame_id: map  # (ro): planning frame; obstacles, robot poses and goals in another frame are rejected (no tf2)
    agent_model: unicycle  # (ro) unicycle | constant_speed: robot model: unicycle (heading and speed controls) or constant_speed (heading)
    max_speed: 1.0  # [0.01, 100]: speed limit of the robot, m/s
    safe_distance: 1.0  # [0.01, 100]: distance to keep from every obstacle centre (unless a cloud point gives its own radius), m
    start: [0.0, 0.0]  # robot position [x, y] in frame_id while no odom or pose has arrived, m; each coordinate within +-1e+07
    goal_tolerance: 0.2  # [0, 100]: the goal counts as reached (no more plans) this close to the robot, m; 0 never
    goal_heading: ignore  # ignore | respect: ignore the goal pose's orientation, or respect it: the plan ends with the goal yaw within goal_heading_tolerance
    goal_heading_tolerance: 0.05  # [0.001, 3.14]: tolerance of a respected goal heading, rad
    robot_frame_offsets: [""]  # (ro): fixed planar transforms for robot poses in other frames, one 'frame x y yaw' each: the pose of that frame's origin in frame_id (m, m, rad); no tf2
    make_plan:
      publish: false  # publish the plans made for ~/make_plan on plan as well (they are always returned)
    risk:
      weight: 0.33  # [0, 1000]: weight alpha of the sensitivity penalty; 0 plans time-optimally
      mode: rcs  # none | rcs | constraint_sensitivity | doc: sensitivity penalty
      relevance: logistic_derivative  # logistic_derivative | gaussian | hat | logistic | cauchy | inverse_square: relevance function of the rcs penalty
      obstacle_weights: uniform  # uniform | crossing_time: per-obstacle weights of the penalty: uniform (Q = alpha I) or crossing_time (obstacle i weighted by (T/2 / t_i)^3, t_i its crossing time on the straight run); a budget search tries both
      track_relevance: false  # weight each obstacle's relevance by the robot's nearness to the obstacle's track, the line its one uncertain velocity component moves it along (an RCS variant; a budget search tries both)
      relevance_spread: 0.0  # [0, 100]: k: take each obstacle's relevance of g / s, s = sqrt(1 + (k sigma t)^2), sigma t the spread of its predicted position (an RCS variant; 0: the paper's; a budget search also tries it with the track relevance)
      track_width: 2.0  # [0.1, 100]: W: the track relevance's width in safe distances r, its weight exp(-(d / (W r))^4) at a distance d from the obstacle's track (a budget search also tries a narrower one)
      constraint_power: 1.0  # (ro) [0.1, 10]: distance power lambda of the collision constraint r^lambda - d^lambda <= 0
      time_budget: 0.0  # [0, 100]: 0: plan with risk.weight; a factor F >= 1: the lowest-risk plan with t_f <= F x the nominal travel time (a cold plan searches the weight and a factor per obstacle, warm re-solves keep them and the arrival time; a new goal or budget stops a running search)
      max_collision_probability: 0.0  # [0, 1]: 0: plan with risk.weight; P in (0, 1): the fastest plan with P_c <= P, or status risk_unattainable with the safest plan found
      max_solves: 450  # [2, 100000]: bound on a budget search's solves (reported as budget_solves); fewer are faster and may find a riskier or slower plan
      max_search_time_s: 10.0  # [0, 3600]: bound on a budget search's wall time, s (checked before each solve and each path priced; 0: none): the best plan found by then is published, with budget_time_limited true (a plan published long after its start is stale for a moving robot)
      publish_progress: true  # publish each better plan a budget search finds while it runs (each meets the budget; the nominal plan first under a time budget), so that a new goal has a plan at once; false: only the search's chosen plan
    intervals: 40  # (ro) [2, 400]: control intervals of the transcription
    substeps: 4  # (ro) [1, 20]: RK4 sub-steps per interval; the collision constraints hold at each
    multistart:
      max_starts: 4  # (ro) [1, 32]: most initial guesses (homotopy classes) of a cold plan
    solver:
      max_time_s: 1.0  # (ro) [0.01, 600]: wall-time limit of one solve (one start of a plan), s
      codegen: true  # (ro): compile the solver's functions to C in a background process, cached on disk by problem structure; interpreted until then, and without a compiler
    replan_rate_hz: 10.0  # [0.01, 200]: highest planning rate; plans only follow changes, Hz
    replan:
      settle_s: 0.005  # [0, 1]: after a change, wait this long without another message before planning, so that one update of many tracks makes one plan, s
      drift_tolerance: 0.5  # [0.001, 1000]: replan when the robot is farther than this from where the plan puts it now, m
    obstacle_timeout_s: 2.0  # [0.01, 86400]: a track (or the cloud snapshot) is dropped after this long without an update, s
    default_velocity_variance: 0.05  # [0, 100]: velocity variance of each component when a message gives none (all-zero covariance), m^2/s^2
    max_obstacles: 20  # [0, 64]: obstacle slots of the problem built at start-up: the most obstacles per plan (the most relevant are kept); can be lowered at run time, not raised
    startup:
      wait_for_obstacles_s: 0.5  # [0, 60]: the first plan waits up to this long after start-up for obstacle data, so that the first (latched) plan sees the obstacles already published, s
    workspace_radius_m: 1000.0  # [1, 1e+06]: a goal farther than this from the robot is refused (WARN), m
    max_travel_time_s: 3600.0  # [1, 1e+06]: a goal not reachable within this time at max_speed, and a plan that takes longer, are refused (WARN), s
    max_future_s: 0.5  # [0, 60]: an obstacle estimate stamped more than this ahead of the node's clock is rejected (as is one older than obstacle_timeout_s), s
    max_obstacle_speed: 20.0  # [0.01, 1000]: an obstacle estimate faster than this is rejected as implausible, m/s
    max_velocity_variance: 100.0  # [0, 1e+06]: an obstacle velocity variance above this is rejected as implausible, m^2/s^2
    max_cloud_points: 10000  # [1, 10000000]: a PointCloud2 with more points than this is rejected whole
    monte_carlo:
      samples: 1000  # [0, 1000000]: Monte Carlo samples of the collision probability of each plan when it is not exact; 0 skips it
      seed: 0  # [0, 2147483647]: seed of the Monte Carlo samples

/**/fake_obstacle_publisher:
  ros__parameters:
    scenario: multi_n3.yaml  # (ro): scenario file, or the name of a reference scenario in config/scenarios
    mode: odometry  # odometry | pointcloud: odometry: one Odometry per obstacle on obstacles; pointcloud: one PointCloud2 on obstacles_cloud
    rate_hz: 10.0  # (ro) [0.1, 100]: publishing rate, Hz
    frame_id: map  # (ro): frame of every message
    seed: 0  # (ro): seed of the true obstacle velocities
    nominal_only: false  # (ro): move the obstacles with their nominal velocities
    publish_goal: true  # (ro): publish the scenario goal on goal_pose
    goal_period_s: 2.0  # (ro) [0.1, 3600]: period of goal republishing, s
    publish_robot: true  # (ro): publish a robot on odom that follows plan open loop
    robot_frame_id: base_link  # (ro): child_frame_id of the robot odometry
