"""Figures (matplotlib, ``[viz]`` extra): maps, visibility graphs and planned paths."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import InputError, PlanningFailed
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


def _frame_workspace(ax: Any, w: float, h: float) -> None:
    """Workspace outline, limits, equal aspect and axis labels."""
    ax.plot([0, w, w, 0, 0], [0, 0, h, h, 0], "k-", lw=1.2)
    ax.set_xlim(-0.3, w + 0.3)
    ax.set_ylim(-0.3, h + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _save(fig: Any, path: str | Path) -> Path:
    """Lay out, write (making its folder) and close a figure."""
    plt = _pyplot()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def _endpoints(
    ax: Any, name: str, start: Any, goal: Any, radius: float, colour: Any, alpha: float = 1.0
) -> None:
    """A robot's start (red) and goal (green) discs, ringed in its colour and named.

    The names are drawn above the discs (and the discs above the paths), so
    every start and goal can be told apart and paired with its path.
    """
    from matplotlib.patches import Circle  # matplotlib is loaded: the axes are its

    for c, fill in ((start, "#d62728"), (goal, "#2ca02c")):
        ax.add_patch(
            Circle(c, radius, facecolor=fill, edgecolor=colour, lw=2.0, alpha=alpha, zorder=4)
        )
        ax.annotate(
            name,
            c,
            fontsize=7,
            fontweight="bold",
            xytext=(5, -11),
            textcoords="offset points",
            zorder=6,
        )


def _map(planner: PrioritizedPlanner) -> tuple[Any, Any, Any]:
    """A figure sized to the workspace with the obstacles, plain and inflated.

    The inflation is the first robot's. Returns (pyplot, figure, axes).
    """
    plt = _pyplot()
    prob = planner.problem
    w, h = prob.world.size
    fig, ax = plt.subplots(figsize=(min(16, 1.0 + w * 0.7), min(12, 1.0 + h * 0.7)), dpi=110)
    for o in planner.graph(prob.robots[0]).cspace.inflated:
        ax.fill(o[:, 0], o[:, 1], facecolor="#c9d6ea", edgecolor="#7f96c2", lw=0.8, ls="--")
    for o in prob.world.obstacles:
        ax.fill(o[:, 0], o[:, 1], facecolor="#3566b5", edgecolor="#1c3f7a", lw=1.0)
    return plt, fig, ax


def plan_figure(planner: PrioritizedPlanner, plan: Plan, path: str | Path, title: str = "") -> None:
    """Draw the map, inflated obstacles, visibility graph (with vertex ids) and paths.

    Like the paper's Figures 5-6: starts red, goals green, one colour per robot.
    """
    plt, fig, ax = _map(planner)
    prob = plan.problem
    w, h = prob.world.size
    g = planner.graph(prob.robots[0])
    e = g.edges
    segs = g.points[e]
    from matplotlib.collections import LineCollection

    ax.add_collection(LineCollection(segs, colors="#b0b0b0", linewidths=0.4, zorder=1))
    if g.n_vertices <= 200:  # above the start and goal discs, which are vertices too
        for i, p in enumerate(g.points):
            ax.annotate(
                str(i),
                p,
                fontsize=6,
                color="#555555",
                xytext=(2, 2),
                textcoords="offset points",
                zorder=5,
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
        # where it stops on the way (segments are rest to rest): also detour and relay
        # stops, which are not vertices of the graph drawn
        ax.plot(wp[1:-1, 0], wp[1:-1, 1], "o", color=col, ms=3.5, zorder=4)
        spec = prob.robot(r.name)
        _endpoints(ax, r.name, spec.start, spec.goal, spec.radius, col, alpha=0.85)
    _frame_workspace(ax, w, h)
    m = plan.metrics()
    ax.set_title(
        (title or plan.problem_name)
        + f" — order {' > '.join(plan.order)}, makespan {m['makespan']:.1f} s, "
        f"min λ2 {m['min_lambda2']:.2f}",
        fontsize=9,
    )
    if len(plan.robots) <= 12:
        ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    _save(fig, path)


def failure_figure(planner: PrioritizedPlanner, path: str | Path, err: PlanningFailed) -> None:
    """Draw a scenario that has no plan: why it may fail, on the map.

    The obstacles (inflated for the first robot), the starts (red) and goals
    (green) with the links between them (the links a tether may count on when
    ``planner.connectivity`` is on — :meth:`PrioritizedPlanner.tether_links`,
    within range and, with line of sight, clear of the obstacles — otherwise the
    communication links), each robot's shortest path alone (thin), the robot
    the failure names ringed in black with its path drawn bold, and the robots
    it names as involved ringed in grey. The title gives the reason. For a
    failed order search (``auto``, ``best``) the robots are those of its last
    failure (the error's ``__cause__``).
    """
    from matplotlib.collections import LineCollection

    from planner.connectivity import communication_links

    plt, fig, ax = _map(planner)
    prob = planner.problem
    last = err.__cause__ if isinstance(err.__cause__, PlanningFailed) else err
    robot, involved = last.robot, set(last.conflicts)
    w, h = prob.world.size
    conn = prob.settings.connectivity
    ends = planner.end_links() if conn else (None, None)
    for which, col, ls, tethered in zip(
        ("start", "goal"), ("#d62728", "#2ca02c"), ("-", "--"), ends, strict=True
    ):
        pts = np.array([getattr(r, which) for r in prob.robots])
        linked = tethered
        if linked is None:
            linked = communication_links(pts, prob.communication, prob.world.obstacles)
        i, j = np.nonzero(np.triu(linked, 1))
        ax.add_collection(
            LineCollection(pts[np.stack([i, j], 1)], colors=col, linewidths=0.9, linestyles=ls,
                           alpha=0.6, zorder=2)
        )  # fmt: skip
    cmap = plt.get_cmap("tab10" if len(prob.robots) <= 10 else "tab20")
    for k, spec in enumerate(prob.robots):
        col = cmap(k % cmap.N)
        named = spec.name == robot
        try:
            wp = planner.solo_plan(spec).waypoints
            ax.plot(wp[:, 0], wp[:, 1], "-", color=col, lw=2.4 if named else 1.0, zorder=3,
                    label=spec.name)  # fmt: skip
        except PlanningFailed:
            pass  # no path even alone: the start and goal alone are drawn
        _endpoints(ax, spec.name, spec.start, spec.goal, spec.radius, col)
        if named or spec.name in involved:
            ring = "k" if named else "#888888"
            for c in (spec.start, spec.goal):
                ring_patch = plt.Circle(c, 1.8 * spec.radius, fill=False, ec=ring, lw=1.5)
                ax.add_patch(ring_patch)
    _frame_workspace(ax, w, h)
    links = "tether links" if conn else "communication links"
    reason = str(err)
    text = reason if len(reason) <= 150 else reason[:147] + "..."
    ax.set_title(
        f"{planner.scenario} — no plan: {text}\n{links} at the starts (red, solid) and at "
        "the goals (green, dashed); each robot's path alone"
        + (f"; {robot} ringed black" if robot else "")
        + (f", involved {', '.join(sorted(involved))} grey" if involved else ""),
        fontsize=8,
    )
    if len(prob.robots) <= 12 and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    _save(fig, path)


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
    _save(fig, path)


def run_figure(run_dir: str | Path, path: str | Path) -> Path:
    """Two panels from a run directory: executed vs planned paths, and λ₂ over time.

    The map shows the obstacles, each robot's executed trace (solid) over its
    reference (dashed), starts (red), goals (green), failed robots (black x)
    and collision points. The λ₂ panel shows the monitor's λ₂, λ₂ from the
    recorded positions, the decentralised estimates (min–max band over the
    robots) and vertical lines at faults and replans.
    """
    import json

    import yaml

    plt = _pyplot()
    run = Path(run_dir)
    with np.load(run / "trajectory.npz") as npz:
        tr = dict(npz)
    sc = yaml.safe_load((run / "scenario.yaml").read_text())
    events = [json.loads(x) for x in (run / "events.jsonl").read_text().splitlines() if x]
    summary = json.loads((run / "summary.json").read_text())
    w, h = sc["workspace"]["size"]
    fig, (ax, bx) = plt.subplots(
        1, 2, figsize=(14, 5.2), dpi=110, gridspec_kw={"width_ratios": [1.35, 1]}
    )
    for o in sc.get("obstacles", []):
        o = np.asarray(o)
        ax.fill(o[:, 0], o[:, 1], facecolor="#3566b5", edgecolor="#1c3f7a", lw=1.0)
    names = [str(n) for n in tr["names"]]
    cmap = plt.get_cmap("tab10" if len(names) <= 10 else "tab20")
    pos, ref = tr["pos"], tr["ref"]
    robots = {r["name"]: r for r in sc["robots"]}
    failed = set(summary.get("failed_robots", []))
    for k, nm in enumerate(names):
        col = cmap(k % cmap.N)
        ax.plot(ref[:, k, 0], ref[:, k, 1], "--", color=col, lw=0.9, alpha=0.7)
        ax.plot(pos[:, k, 0], pos[:, k, 1], "-", color=col, lw=1.8, label=nm)
        r = robots[nm]
        _endpoints(ax, nm, r["start"], r["goal"], r["radius"], col, alpha=0.8)
        if nm in failed:
            ax.plot(pos[-1, k, 0], pos[-1, k, 1], "kx", ms=12, mew=2.5, zorder=5)
    t = tr["t"]
    for e in events:
        if e["kind"] == "collision" and e.get("robots"):
            k = names.index(e["robots"][0])
            i = min(int(np.searchsorted(t, e["t"])), len(t) - 1)
            ax.plot(pos[i, k, 0], pos[i, k, 1], "o", mfc="none", mec="k", ms=9, zorder=6)
    _frame_workspace(ax, w, h)
    head = "success" if summary["success"] else f"FAILED: {summary['reason'][:60]}"
    mk = summary.get("makespan")
    ax.set_title(
        f"{sc['name']} — {head}; makespan "
        + (f"{mk:.1f} s" if mk is not None else "n/a")
        + f", {summary['collisions']} collisions, {summary['replans']} replans",
        fontsize=9,
    )
    if len(names) <= 12:
        ax.legend(loc="upper left", fontsize=7, framealpha=0.85)
    mt = tr["monitor_t"]
    if len(mt) and "lambda2_true" in tr:
        bx.plot(mt, tr["lambda2_true"], color="#444444", lw=1.0, label="λ2 from positions")
    if len(mt) and summary.get("monitor", True):
        bx.plot(mt, tr["lambda2"], color="#1f77b4", lw=1.6, label="λ2 measured (monitor)")
    if "decentralised_t" in tr and len(tr["decentralised_t"]):
        est = tr["lambda2_decentralised"]
        with np.errstate(all="ignore"):
            lo, hi = np.nanmin(est, axis=1), np.nanmax(est, axis=1)
        bx.fill_between(
            tr["decentralised_t"],
            lo,
            hi,
            color="#ff7f0e",
            alpha=0.35,
            step="post",
            label="decentralised estimates (min–max)",
        )
    for e in events:
        if e["kind"] in ("fault", "replan"):
            col = "#d62728" if e["kind"] == "fault" else "#2ca02c"
            bx.axvline(e["t"], color=col, ls=":", lw=1.2)
            label = e.get("fault", "replan")
            y = 0.02 if e["kind"] == "fault" else 0.75  # faults low, replans high: no overlap
            bx.annotate(
                label,
                (e["t"], y),
                xycoords=bx.get_xaxis_transform(),
                fontsize=7,
                color=col,
                rotation=90,
                xytext=(2, 0),
                textcoords="offset points",
            )
    bx.axhline(sc["communication"].get("min_lambda2", 0.0), color="r", ls="--", lw=0.8)
    bx.set_xlabel("t [s]")
    bx.set_ylabel("λ2")
    bx.set_title(
        f"time disconnected {summary.get('time_disconnected', 0.0):.2f} s "
        "(red: faults, green: replans)",
        fontsize=9,
    )
    bx.legend(loc="upper right", fontsize=7)
    return _save(fig, path)
