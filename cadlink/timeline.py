"""The clearance timeline of a plan (``cadlink plan --margin M --plot FILE.png``).

What a programmer reads at a glance instead of the JSON: for the pairs that
come closest (:meth:`cadlink.planning.PlanTally.clearances`), the certified
distance interval ``[lower, upper]`` against time, the margin as a line,
the steps where a pair collides and the stretches the continuous check could
not certify (:attr:`~detector.trajectories.Segment.uncertified`) shaded,
each first contact and each first time within the margin marked. A pair's
line is broken at the steps where the broad phase separated it by more than
the margin (its distance exceeded the margin there and was not computed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .planning import PlanRun

__all__ = ["PAIRS", "plot_clearance"]

#: pairs drawn (the closest ones); the JSON lists them all
PAIRS = 6


def _short(path: str) -> str:
    return path.rsplit("/", 1)[-1] or path


def plot_clearance(run: PlanRun, path, pairs: int = PAIRS) -> None:
    """Draw the run's clearance timeline to the PNG ``path`` (the run needs
    a margin: its listed pairs carry their distance queries)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if run.margin is None:
        raise ValueError("the clearance timeline needs the distances of a margin")
    times = np.asarray(run.times, dtype=float)
    index = {t: k for k, t in enumerate(run.times)}
    series = run.tally.clearances()[:pairs]
    fig, ax = plt.subplots(figsize=(10, 4.8))
    colours = plt.get_cmap("tab10").colors
    top = 3.0 * run.margin
    for n, c in enumerate(series):
        lo, up = np.full(len(times), np.nan), np.full(len(times), np.nan)
        k = np.array([index[t] for t in c.times], dtype=int)
        lo[k], up[k] = c.lower, c.upper
        colour = colours[n % len(colours)]
        ax.fill_between(times, lo, up, color=colour, alpha=0.2, linewidth=0)
        ax.plot(times, up, "-", color=colour, lw=1.3, marker="." if len(times) < 60 else None,
                label=f"{_short(c.a)} – {_short(c.b)} (least {c.least:.4g})")
        ax.plot(times, lo, ":", color=colour, lw=0.8)
        finite = np.asarray(c.upper)[np.isfinite(c.upper)]
        if len(finite):
            top = max(top, min(1.15 * float(np.max(finite)), 20.0 * run.margin))
    ax.axhline(run.margin, color="tab:red", ls="--", lw=1.2, label=f"margin {run.margin:g}")
    # a colliding step is an instant: shaded half a step either side, at most
    # 0.5 % of the program (a coarse program's steps say nothing in between)
    span = float(times[-1] - times[0]) if len(times) > 1 else 1.0
    step = min(0.5 * float(np.min(np.diff(times))), 0.005 * span) if len(times) > 1 else 0.0
    shaded = False
    for s in run.spans():
        ax.axvspan(s.first_time - step, s.last_time + step, color="tab:red",
                   alpha=0.15, lw=0, label=None if shaded else "colliding steps")
        shaded = True
    grey = False
    for seg in run.segments or ():
        for _, _, t0, t1 in seg.uncertified:
            ax.axvspan(t0, t1, facecolor="0.6", alpha=0.3, hatch="//", lw=0,
                       label=None if grey else "motion not certified")
            grey = True
    near = [s.first_near for s in run.segments or () if s.first_near is not None]
    if near:
        ax.plot(near, np.full(len(near), run.margin), "v", color="tab:orange", ms=8,
                label="motion first within the margin")
    hits = [s.first_collision for s in run.segments or () if s.first_collision is not None]
    hits += [s.first_time for s in run.spans()]
    first = run.first_contact_time
    if hits:
        ax.plot(hits, np.zeros(len(hits)), "x", color="tab:red", ms=9, mew=2,
                label="first contact (per pair or segment)")
    if first is not None:
        ax.annotate(f"first contact t = {first:.7g}", (first, 0.0), xytext=(8, 18),
                    textcoords="offset points", color="tab:red",
                    arrowprops={"arrowstyle": "->", "color": "tab:red"})
    ax.set_ylim(0.0, top)
    if len(times):
        ax.set_xlim(times[0], times[-1] if len(times) > 1 else times[0] + 1.0)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("certified distance (stage units)")
    name = Path(run.scene.file).name if run.scene.file else "scene"
    ax.set_title(f"cadlink plan: {name}, {len(times)} steps, margin {run.margin:g} — "
                 f"band: certified [lower, upper]; dotted: lower", fontsize=9)
    if not series:
        ax.text(0.5, 0.5, "no pair with a moving link came within the margin's bounds",
                transform=ax.transAxes, ha="center", va="center")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
