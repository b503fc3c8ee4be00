"""Bookkeeping of the planner node, free of ROS: the latest obstacle estimates of tracks and clouds.

The node (:mod:`rcs_planner.ros.node`) stores what its subscriptions receive in these plain
objects and, on its planning timer, asks them for the obstacles to plan with. Times are
float seconds of one clock (the node's); an :class:`Estimate` keeps both the time the
estimate refers to (the message stamp) and the time it was received, which decides when a
track is dropped.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from rcs_planner.planning.obstacles import ObstacleArrays
from rcs_planner.planning.scene import Obstacle

__all__ = ["CloudSnapshot", "Estimate", "TrackTable"]


@dataclass(frozen=True)
class Estimate:
    """One obstacle estimate: the obstacle as it was at ``stamp``, received at ``received``."""

    obstacle: Obstacle
    stamp: float
    received: float

    def at(self, t: float) -> Obstacle:
        """The obstacle propagated along its nominal velocity from its stamp to time ``t``."""
        return self.obstacle.propagated(float(t) - self.stamp)


class TrackTable:
    """The latest estimate of each track, keyed by track id; a track expires without updates."""

    def __init__(self) -> None:
        self._tracks: dict[str, Estimate] = {}

    def update(self, obstacle: Obstacle, stamp: float, received: float) -> None:
        """Store ``obstacle`` (at ``stamp``) as the latest estimate of track ``obstacle.id``."""
        if not obstacle.id:
            raise ValueError("track '': an obstacle needs an id to be tracked")
        self._tracks[obstacle.id] = Estimate(obstacle, float(stamp), float(received))

    def expire(self, now: float, timeout: float) -> list[str]:
        """Drop the tracks not updated for more than ``timeout`` seconds before ``now``; their ids."""
        old = [key for key, est in self._tracks.items() if now - est.received > timeout]
        for key in old:
            del self._tracks[key]
        return old

    def estimates(self) -> list[Estimate]:
        """The current estimates, ordered by track id (a stable order keeps the NLP structure)."""
        return [self._tracks[key] for key in sorted(self._tracks)]

    def __len__(self) -> int:
        return len(self._tracks)

    def __contains__(self, track_id: object) -> bool:
        return track_id in self._tracks


@dataclass(frozen=True)
class CloudSnapshot:
    """All obstacles of one point cloud (as columns, observed at ``stamp``); a newer snapshot
    replaces it as a whole."""

    arrays: ObstacleArrays
    stamp: float
    received: float

    @classmethod
    def of(cls, obstacles: Iterable[Obstacle] | ObstacleArrays, stamp: float, received: float) -> CloudSnapshot:
        """A snapshot of ``obstacles`` that were observed at ``stamp``."""
        arrays = obstacles if isinstance(obstacles, ObstacleArrays) else ObstacleArrays.of(list(obstacles))
        return cls(arrays, float(stamp), float(received))

    def __len__(self) -> int:
        return len(self.arrays)

    def at(self, t: float) -> ObstacleArrays:
        """The obstacles propagated along their nominal velocities from the stamp to time ``t``."""
        return self.arrays.propagated(float(t) - self.stamp)

    def expired(self, now: float, timeout: float) -> bool:
        """True when the snapshot is older than ``timeout`` seconds at ``now``."""
        return now - self.received > timeout
