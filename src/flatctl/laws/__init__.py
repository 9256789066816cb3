"""Feedback laws as symbolic objects (stage 4 of the pipeline).

Owns :class:`FeedbackLaw` -- the one object every later stage consumes -- and the laws of
the chapter: the pose law (3.10)/(3.11) of Example 3.2.1 on the polar system (3.9) and
in the goal frame, and the flatness tracker (3.4) of Example 3.1.1 with its kinematic
(stateful) form. The tracker families of section 3.1 that need more than one formula (the
time-varying LQR, the MPC) live in :mod:`flatctl.trackers`.

May import: :mod:`flatctl.errors`, :mod:`flatctl.symbolic`, :mod:`flatctl.verify`,
:mod:`flatctl.flat`. No CasADi, no python-control.
"""

from ..symbolic import DIAGNOSTIC_NAMES, FeedbackLaw
from ._pose import (
    POSE_RHO_EPS,
    pose_feedback_law,
    pose_law,
    pose_lyapunov,
    pose_polar_map,
    pose_system,
)
from ._tracking import (
    DIRECTION,
    TRACKER_OMEGA_MAX,
    TRACKER_V_MAX,
    extended_unicycle_tracking_law,
    initial_speed,
    initial_speed_expr,
    kinematic_tracking_law,
    tracking_law,
)

__all__ = [
    "DIAGNOSTIC_NAMES",
    "DIRECTION",
    "POSE_RHO_EPS",
    "TRACKER_OMEGA_MAX",
    "TRACKER_V_MAX",
    "FeedbackLaw",
    "extended_unicycle_tracking_law",
    "initial_speed",
    "initial_speed_expr",
    "kinematic_tracking_law",
    "pose_feedback_law",
    "pose_law",
    "pose_lyapunov",
    "pose_polar_map",
    "pose_system",
    "tracking_law",
]
