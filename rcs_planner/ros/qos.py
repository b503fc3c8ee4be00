"""The quality of service of each topic, chosen per topic: the planner node's, then what the fake
obstacle publisher offers as a tracker, a base driver and a goal tool would."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: queue of the ``obstacles`` subscription: a tracker's burst of this many tracks is kept whole
OBSTACLE_QUEUE_DEPTH = 1000
#: tracked obstacles: best effort (matches reliable and best-effort trackers); deep enough to
#: keep the latest message of every track of a large update
OBSTACLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=OBSTACLE_QUEUE_DEPTH,
                          reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
#: obstacle clouds: only the newest snapshot matters
CLOUD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
#: robot odometry: only the newest state matters
ODOM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)
#: goals are rare and must not be lost; volatile so that volatile publishers (rviz) match
GOAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: plan, trajectory and markers: latched, so late subscribers get the current plan
PLAN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: diagnostics as diagnostic_updater publishes them
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)

# ----------------------------------------------------------------------------- fake_obstacle_publisher
#: tracker output: sensor data, best effort
TRACKER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
#: robot odometry, as a base driver publishes it (reliable; best-effort subscribers match too)
DRIVER_ODOM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
#: the goal, latched for late subscribers that ask for transient local
LATCHED_GOAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
