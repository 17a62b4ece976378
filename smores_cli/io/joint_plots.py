"""``smores plot --kind joints``: a deploy phase's joint angles and motor torques against time (issue 18).

Reads the ``/modules/<id>/joints`` messages (``smores.JointState``) of a run log: the upper panel draws every
joint that moved (its angle, degrees), the lower the torque each of those joints' motors held (N m, low-passed
as logged) with the model's limits of the DOFs drawn (``docs/joints.md``) as red lines.  A wheel that rolled
freely on the floor (it held no torque) is left out.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from smores_cli.core import SMORES_EP, Dof, InputError

__all__ = ["joint_figure"]

_DOFS = (Dof.LEFT, Dof.RIGHT, Dof.PAN, Dof.TILT)  # the logged columns' order
_STYLES = {Dof.LEFT: ":", Dof.RIGHT: "-.", Dof.PAN: "--", Dof.TILT: "-"}
_MOVED = 0.01  # rad: a joint that moved less than this (a held joint giving a little) is left out
_HELD = 0.01  # N m: ... and a wheel that held less than this torque (it rolled freely on the floor)


def joint_figure(run) -> Figure:
    """The joints figure of ``run`` (a :class:`~smores_cli.io.runlog.Run`).

    Raises
    ------
    InputError
        When the log has no joint states (no deploy phase).
    """
    series = {m: a for m, a in run.joints.items() if len(a)}
    if not series:
        raise InputError("the log has no /modules/<id>/joints messages (no deploy phase)", field="--kind",
                         expected="a log of smores simulate with a plan that has a deploy phase")
    moving = [(m, i, d) for m, a in series.items() for i, d in enumerate(_DOFS)
              if np.ptp(a[:, 1 + i]) >= _MOVED and (d in (Dof.PAN, Dof.TILT) or a[:, 5 + i].max() >= _HELD)]
    cmap = _palette(len(series))
    color = dict(zip(series, cmap, strict=True))
    fig = Figure(figsize=(9, 7), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    for m, i, d in moving:
        a = series[m]
        top.plot(a[:, 0], np.degrees(a[:, 1 + i]), _STYLES[d], color=color[m], lw=1.4, label=f"{m} {d.value}")
        bottom.plot(a[:, 0], a[:, 5 + i], _STYLES[d], color=color[m], lw=1.2)
    limits: dict = {}
    for d in sorted({d for _, _, d in moving}, key=_DOFS.index):
        limits.setdefault(SMORES_EP.torque_limit(d), []).append(d)
    for limit, dofs in limits.items():
        bottom.axhline(limit, color="#d62728", ls=_STYLES[dofs[-1]], lw=0.9)
        bottom.annotate(f"{'/'.join(d.value for d in dofs)} limit {limit:g} N m", (0.005, limit),
                        xycoords=("axes fraction", "data"), va="bottom", fontsize=8, color="#d62728")
    top.set_ylabel("joint angle (deg)")
    bottom.set_ylabel("motor torque (N m)")
    bottom.set_xlabel("time (s)")
    for ax in (top, bottom):
        ax.grid(True, lw=0.4, alpha=0.5)
    if moving and len(moving) <= 24:
        top.legend(loc="best", fontsize=8, ncol=max(1, math.ceil(len(moving) / 8)))
    name = run.attachments.get("plan.json", {}).get("name") if isinstance(run.attachments.get("plan.json"), dict) \
        else None
    top.set_title(f"Deploy phase: {len(moving)} joint(s) of {len(series)} module(s)" + (f" - {name}" if name else ""))
    return fig


def _palette(n: int) -> list:
    from matplotlib import colormaps

    cmap = colormaps["tab10" if n <= 10 else "tab20"]
    return [cmap(i % cmap.N) for i in range(n)]
