"""Matplotlib figures of flatctl results.

:func:`plot_trajectory` draws a planned reference x_d(t), u_d(t) (section 3.1, step 1):
the path in the plane with heading arrows, start and goal, disc obstacles, and the
inputs (zero-order hold) against time with their bounds. Figures are built on the
non-interactive Agg canvas, never through pyplot's global state, so plotting works on
machines without a display and does not open windows.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from .trajectory import Trajectory
from .transcription import planar_structure

__all__ = ["plot_trajectory"]

_FORMATS = (".png", ".pdf")
_ARROWS = 15


def _problem_value(traj: Trajectory, name: str, default):
    return getattr(traj.problem, name, default) if traj.problem is not None else default


def _heading_index(traj: Trajectory) -> int | None:
    st = planar_structure(traj.system)
    if st is not None:
        return st.theta
    return traj.state_names.index("theta") if "theta" in traj.state_names else None


def _draw_path(ax, traj: Trajectory, obstacles, margin: float) -> None:
    ix, iy = traj.state_names.index("x"), traj.state_names.index("y")
    dense, _ = traj.at(np.linspace(0.0, traj.tf, 10 * traj.N + 1))
    ax.plot(dense[ix], dense[iy], "k-", lw=1.5, label="path")
    ith = _heading_index(traj)
    if ith is not None:
        pick = np.linspace(0, traj.N, min(_ARROWS, traj.N + 1)).round().astype(int)
        th = traj.states[ith, pick]
        span = max(np.ptp(dense[ix]), np.ptp(dense[iy]), 1e-9)
        ax.quiver(traj.states[ix, pick], traj.states[iy, pick], np.cos(th), np.sin(th),
                  angles="xy", scale_units="xy", scale=12.0 / span, width=0.004,
                  color="tab:blue", label="heading")
    ax.plot(*traj.states[[ix, iy], 0], "o", ms=10, color="tab:green", label="start")
    ax.plot(*traj.states[[ix, iy], -1], "s", ms=10, color="tab:red", label="goal")
    for cx, cy, r in obstacles:
        ax.add_patch(Circle((cx, cy), r, color="tab:gray", alpha=0.5))
        if margin > 0:
            ax.add_patch(Circle((cx, cy), r + margin, fill=False, ls=":", color="tab:gray"))
    ax.set(xlabel="x", ylabel="y", title=f"{traj.system.name}: path, tf = {traj.tf:.4g} s")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True)
    ax.legend(loc="best", fontsize="small")


def _draw_inputs(ax, traj: Trajectory, bounds: Mapping) -> None:
    for k, name in enumerate(traj.input_names):
        (line,) = ax.plot(traj.times, traj.inputs[k], drawstyle="steps-post", lw=1.5,
                          label=name)
        for value in bounds.get(name, ()):
            if value is not None and np.isfinite(value):
                ax.axhline(value, ls="--", lw=1, color=line.get_color())
    ax.set(xlabel="t [s]", ylabel="input", title="inputs (zero-order hold) and bounds")
    ax.grid(True)
    ax.legend(loc="best", fontsize="small")


def _save(fig: Figure, path, overwrite: bool) -> None:
    path = Path(path)
    if path.suffix.lower() not in _FORMATS:
        raise ValueError(f"Cannot save a figure as {str(path)!r}: the name must end in one of "
                         f"{_FORMATS}. Fix: e.g. plan.png.")
    if path.exists() and not overwrite:
        raise FileExistsError(f"{str(path)!r} exists; flatctl does not overwrite files. Fix: "
                              "choose another name or pass overwrite=True.")
    with open(path, "wb" if overwrite else "xb") as fh:
        fig.savefig(fh, format=path.suffix.lower()[1:], dpi=120)


def plot_trajectory(traj: Trajectory, *, bounds: Mapping | None = None,
                    obstacles: Sequence = (), path=None, overwrite: bool = False) -> Figure:
    """Path with heading arrows, start/goal, obstacles; inputs vs time with bounds.

    Parameters
    ----------
    traj : Trajectory
        Needs states named ``x`` and ``y`` for the path panel (else inputs only).
    bounds : mapping, optional
        ``{input: (lo, hi)}`` drawn as dashed lines; default the bounds of
        ``traj.problem``.
    obstacles : sequence of (cx, cy, r)
        Discs to draw, in addition to those of ``traj.problem``.
    path : str or Path, optional
        Save the figure there (``.png`` or ``.pdf``).
    overwrite : bool
        Replace an existing file at ``path``.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    FileExistsError
        ``path`` exists and ``overwrite`` is False.
    ValueError
        ``path`` does not end in .png or .pdf.

    Examples
    --------
    >>> from flatctl.models import unicycle
    >>> traj = Trajectory(unicycle(), [0.0, 1.0], [[0, 0.5], [0, 0], [0, 0]],
    ...                   [[0.5, 0.5], [0, 0]])
    >>> len(plot_trajectory(traj).axes)
    2
    """
    bounds = dict(_problem_value(traj, "bounds", {}) if bounds is None else bounds)
    shown = list(_problem_value(traj, "obstacles", ()))
    shown += [tuple(o) for o in obstacles if tuple(o) not in shown]
    planar = {"x", "y"} <= set(traj.state_names)
    fig = Figure(figsize=(12, 4.5) if planar else (6, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2) if planar else [fig.subplots(1, 1)]
    if planar:
        _draw_path(axes[0], traj, shown, _problem_value(traj, "obstacle_margin", 0.0))
    _draw_inputs(axes[-1], traj, bounds)
    if path is not None:
        _save(fig, path, overwrite)
    return fig
