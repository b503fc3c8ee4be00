"""``~/make_plan`` (nav_msgs/srv/GetPlan): a plan on request, as move_base offered it.

The request's start (an empty frame: the robot) and goal are checked like a goal message; the
plan is solved cold by the planning worker between two updates, with the current obstacles,
and returned as a Path in the form of ``plan``. A request that cannot be planned gets an empty
path, a logged warning and a WARN status with the reason.
"""

from __future__ import annotations

import math

from nav_msgs.srv import GetPlan
from rclpy.task import Future

from msg_adapters import path_from_plan, trajectory_from_plan, yaw_from_quaternion

__all__ = ["MakePlanService"]


class MakePlanService:
    """The ``~/make_plan`` handler of :class:`~rcs_planner.ros.node.RcsPlannerNode` (a mixin: it uses the
    node's ``report``, ``_worker``, ``_scheduler``, ``_requests``, ``_scene()`` and publishers)."""

    async def _on_make_plan(self, request: GetPlan.Request, response: GetPlan.Response) -> GetPlan.Response:
        """``~/make_plan``: a plan from the request's start (empty frame: the robot) to its goal with the
        current obstacles, solved by the worker between updates; an empty path and a reason when the
        request cannot be planned."""
        response.plan.header.frame_id = self.frame_id
        response.plan.header.stamp = self.get_clock().now().to_msg()
        now = self._now()
        s = self._settings()
        if request.start.header.frame_id:
            p = request.start.pose.position
            start = (float(p.x), float(p.y))
            if request.start.header.frame_id != self.frame_id:
                return self._request_refused(response, f"make_plan: start: header.frame_id: frame "
                                                       f"{request.start.header.frame_id!r} differs from planning "
                                                       f"frame {self.frame_id!r}")
            if not all(math.isfinite(v) for v in start):
                return self._request_refused(response, f"make_plan: start: pose.position is {start}")
        else:
            start = self._robot_position(s)
        why = self._goal_problem("make_plan: goal", request.goal, start)
        if why is not None:
            return self._request_refused(response, why)
        if self._worker is None or not self._scheduler.ready_flag:
            return self._request_refused(response, "make_plan: the problem is not built yet")
        goal = (float(request.goal.pose.position.x), float(request.goal.pose.position.y))
        yaw = yaw_from_quaternion(request.goal.pose.orientation, "make_plan: goal", "pose.orientation")
        scene, info, problem = self._scene(start, goal, yaw, now, s, "make_plan")
        if scene is None:
            return self._request_refused(response, f"make_plan: {problem[2]}")
        future = Future()
        key = id(future)
        self._requests[key] = future
        self._worker.request(scene, lambda plan, error: self._post(("request", key, plan, error)))
        plan, error = await future
        if error or plan is None or not plan.solved:
            return self._request_refused(response, f"make_plan: {error or ('solve ' + plan.status.value)}")
        path = path_from_plan(plan, self.frame_id, now, goal=goal, goal_yaw=info.get("goal_yaw"))
        response.plan = path
        if self.get_parameter("make_plan.publish").value and self._active:
            self._plan_pub.publish(path)
            self._trajectory_pub.publish(trajectory_from_plan(plan, self.frame_id, now, goal=goal,
                                                              goal_yaw=info.get("goal_yaw")))
        return response

    def _request_refused(self, response: GetPlan.Response, reason: str) -> GetPlan.Response:
        """An empty path for a request that cannot be planned, with the reason logged and on /diagnostics."""
        self.report.refused_request(reason, self._now())
        response.plan.poses = []
        return response
