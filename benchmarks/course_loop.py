"""The course exercise's simulation loop, kept as the baseline of bench_simulate.py.

``simulate_car_dyn`` follows the course's utility of that name: a Python loop over the
time grid that asks a Python controller for (V, om) at the current state, adds Gaussian
noise, and integrates the unicycle (3.7) over one step with ``scipy.integrate.odeint``
(zero-order hold). :class:`PoseController` is the pose law (3.11) written with ``math``
and numpy the way the exercise asks for it, with the same goal frame, wraps, final
approach and clipping as :func:`flatctl.laws.pose_feedback_law`, so both sides compute
the same law.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import odeint


def wrap_to_pi(a: float) -> float:
    """Angle in [-pi, pi), as the exercise's utility computes it."""
    return (a + math.pi) % (2 * math.pi) - math.pi


class PoseController:
    """Pose stabilization (3.11) in the goal frame, with clipping of V and om."""

    def __init__(self, x_g, y_g, th_g, k1=1.0, k2=1.0, k3=1.0, V_max=0.5, om_max=1.0,
                 rho_eps=1e-4):
        self.goal = (x_g, y_g, th_g)
        self.k1, self.k2, self.k3 = k1, k2, k3
        self.V_max, self.om_max, self.rho_eps = V_max, om_max, rho_eps

    def compute_control(self, x, y, th, t):
        x_g, y_g, th_g = self.goal
        c, s = math.cos(th_g), math.sin(th_g)
        xr, yr = c * (x - x_g) + s * (y - y_g), -s * (x - x_g) + c * (y - y_g)
        thr = th - th_g
        rho = math.hypot(xr, yr)
        if rho < self.rho_eps:  # final approach: turn in place to the goal heading
            V, om = 0.0, -self.k2 * wrap_to_pi(thr)
        else:
            alpha = wrap_to_pi(math.atan2(yr, xr) - thr + math.pi)
            delta = wrap_to_pi(alpha + thr)
            V = self.k1 * rho * math.cos(alpha)
            om = self.k2 * alpha + self.k1 * np.sinc(alpha / math.pi) * math.cos(alpha) * (
                alpha + self.k3 * delta)
        return (float(np.clip(V, -self.V_max, self.V_max)),
                float(np.clip(om, -self.om_max, self.om_max)))


def car_dyn(x, t, ctrl, noise):
    u_0, u_1 = ctrl[0] + noise[0], ctrl[1] + noise[1]
    return [u_0 * np.cos(x[2]), u_0 * np.sin(x[2]), u_1]


def simulate_car_dyn(x_0, y_0, th_0, times, controller=None, actions=None, noise_scale=0.0,
                     rng=None):
    """States (N, 3) and controls (N - 1, 2) on the grid ``times`` (the exercise's loop)."""
    if controller is None and actions is None:
        raise ValueError("simulate_car_dyn needs a controller or a list of actions.")
    rng = np.random.default_rng() if rng is None else rng
    x = np.array([x_0, y_0, th_0], dtype=float)
    N = len(times)
    states, ctrl = np.zeros((N, 3)), np.zeros((N - 1, 2))
    w = noise_scale * rng.standard_normal((N - 1, 2))
    for i, t in enumerate(times[:-1]):
        states[i] = x
        if controller is not None:
            ctrl[i] = controller.compute_control(x[0], x[1], x[2], t)
        else:
            ctrl[i] = actions[i]
        x = odeint(car_dyn, x, np.array([t, times[i + 1]]), args=(ctrl[i], w[i]))[1]
    states[-1] = x
    return states, ctrl
