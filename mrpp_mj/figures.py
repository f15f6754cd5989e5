"""Figures (matplotlib, ``[viz]`` extra): maps, visibility graphs and planned paths."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from planner.errors import InputError
from planner.plan import Plan
from planner.prioritized import PrioritizedPlanner


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # pragma: no cover - depends on the install
        raise InputError("figures need matplotlib: pip install 'mrpp-mj[viz]'") from None
    return plt


def plan_figure(planner: PrioritizedPlanner, plan: Plan, path: str | Path, title: str = "") -> None:
    """Draw the map, inflated obstacles, visibility graph (with vertex ids) and paths.

    Like the paper's Figures 5-6: starts red, goals green, one colour per robot.
    """
    plt = _pyplot()
    prob = plan.problem
    w, h = prob.world.size
    fig, ax = plt.subplots(figsize=(min(16, 1.0 + w * 0.7), min(12, 1.0 + h * 0.7)), dpi=110)
    first = prob.robots[0]
    g = planner.graph(first)
    cs = g.cspace
    for o in cs.inflated:
        ax.fill(o[:, 0], o[:, 1], facecolor="#c9d6ea", edgecolor="#7f96c2", lw=0.8, ls="--")
    for o in prob.world.obstacles:
        ax.fill(o[:, 0], o[:, 1], facecolor="#3566b5", edgecolor="#1c3f7a", lw=1.0)
    e = g.edges
    segs = g.points[e]
    from matplotlib.collections import LineCollection

    ax.add_collection(LineCollection(segs, colors="#b0b0b0", linewidths=0.4, zorder=1))
    if g.n_vertices <= 200:
        for i, p in enumerate(g.points):
            ax.annotate(
                str(i), p, fontsize=6, color="#555555", xytext=(2, 2), textcoords="offset points"
            )
    ax.plot(g.points[:, 0], g.points[:, 1], ".", color="#777777", ms=3, zorder=2)
    cmap = plt.get_cmap("tab10" if len(plan.robots) <= 10 else "tab20")
    for k, r in enumerate(plan.robots):
        col = cmap(k % cmap.N)
        wp = r.waypoints
        ax.plot(
            wp[:, 0],
            wp[:, 1],
            "-",
            color=col,
            lw=2.2,
            zorder=3,
            label=f"{r.name}: {r.length:.1f} m, {r.arrival_time:.1f} s",
        )
        spec = prob.robot(r.name)
        ax.add_patch(plt.Circle(spec.start, spec.radius, color="#d62728", zorder=4))
        ax.add_patch(plt.Circle(spec.goal, spec.radius, color="#2ca02c", zorder=4))
        ax.annotate(r.name, spec.start, fontsize=7, xytext=(4, -9), textcoords="offset points")
    ax.plot([0, w, w, 0, 0], [0, 0, h, h, 0], "k-", lw=1.2)
    ax.set_xlim(-0.3, w + 0.3)
    ax.set_ylim(-0.3, h + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    m = plan.metrics()
    ax.set_title(
        (title or plan.problem_name)
        + f" — order {' > '.join(plan.order)}, makespan {m['makespan']:.1f} s, "
        f"min λ2 {m['min_lambda2']:.2f}",
        fontsize=9,
    )
    if len(plan.robots) <= 12:
        ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def lambda2_figure(plan: Plan, path: str | Path) -> None:
    """λ₂ of the planned communication graph over time."""
    plt = _pyplot()
    t = plan.time_grid(0.02)
    lam = plan.lambda2(t)
    fig, ax = plt.subplots(figsize=(7, 3), dpi=110)
    ax.plot(t, lam, lw=1.5)
    ax.axhline(plan.problem.communication.min_lambda2, color="r", ls="--", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("λ2")
    ax.set_ylim(bottom=min(0.0, float(np.min(lam))) - 0.05)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
