"""Figures of a walk: top view (footsteps, COM, ZMP, measured COP) and time series."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from services.simulation.records import WalkResult  # noqa: E402

FOOT = (0.100, 0.065)  # m, sole rectangle drawn for each footstep


def _sole(ax, x: float, y: float, yaw: float, **kw) -> None:  # type: ignore[no-untyped-def]
    hl, hw = FOOT[0] / 2, FOOT[1] / 2
    c, s = math.cos(yaw), math.sin(yaw)
    pts = [
        (x + c * a - s * b, y + s * a + c * b)
        for a, b in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))
    ]
    ax.add_patch(Polygon(pts, closed=True, fill=False, **kw))


def plot_walk(result: WalkResult, path: str | Path, title: str = "") -> Path:
    """Write a PNG of the walk to `path`; returns the path."""
    recs = result.records
    t = [r.obs.t for r in recs]
    com = [r.sample.com for r in recs]
    zref = [r.sample.zmp_ref for r in recs]
    zmp = [r.sample.zmp for r in recs]
    cop = [(r.obs.t, r.obs.cop) for r in recs if r.obs.cop is not None]
    fig, (top, xs, ys) = plt.subplots(
        3, 1, figsize=(8, 11), gridspec_kw={"height_ratios": [2, 1, 1]}
    )
    for fs in result.footsteps:
        p = fs.landing
        _sole(top, p.x, p.y, p.theta, color="tab:blue" if fs.swing == "left" else "tab:red", lw=0.8)
    top.plot([c[0] for c in com], [c[1] for c in com], "k-", lw=1, label="COM (planned)")
    top.plot([z[0] for z in zref], [z[1] for z in zref], "g--", lw=0.8, label="ZMP reference")
    top.plot([c[1][0] for c in cop], [c[1][1] for c in cop], ".", ms=1, color="tab:orange",
             label="COP (measured)")  # fmt: skip
    top.set_aspect("equal")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.legend(loc="best", fontsize=8)
    top.set_title(title or f"{len(result.footsteps)} steps, fallen={result.fallen}")
    for ax, i, name in ((xs, 0, "x"), (ys, 1, "y")):
        ax.plot(t, [z[i] for z in zref], "g--", lw=0.8, label="ZMP reference")
        ax.plot(t, [z[i] for z in zmp], "b-", lw=0.8, label="ZMP of the planned COM")
        ax.plot([c[0] for c in cop], [c[1][i] for c in cop], ".", ms=1, color="tab:orange",
                label="COP (measured)")  # fmt: skip
        ax.plot(t, [c[i] for c in com], "k-", lw=1, label="COM (planned)")
        ax.set_ylabel(f"{name} (m)")
        ax.legend(loc="best", fontsize=7)
    ys.set_xlabel("t (s)")
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
