"""Paper-style plan reports (the tables of the paper's Section 4, on our numbers)."""

from __future__ import annotations

from typing import Any

import numpy as np

from planner.connectivity import algebraic_connectivity
from planner.plan import Plan
from planner.prioritized import PrioritizedPlanner
from planner.rounds import ROUNDS_STOPPED


def plan_report(planner: PrioritizedPlanner, plan: Plan, baseline: Plan | None) -> dict[str, Any]:
    """Numbers behind the paper-style table.

    Args:
        planner: the planner (for graphs).
        plan: the plan to report.
        baseline: the same scenario planned with connectivity maintenance off.
    """
    prob = plan.problem
    t = plan.time_grid(0.01)
    rows = []
    for k, name in enumerate(plan.order):
        r = plan.robot(name)
        seg = np.linalg.norm(np.diff(r.waypoints, axis=0), axis=1)
        sub = plan.order[: k + 1]
        lam = float(plan.lambda2(t, sub).min()) if k > 0 else 0.0
        rows.append(
            {
                "robot": name,
                "vertex_ids": list(r.vertex_ids),
                "segments": seg.round(3).tolist(),
                "length": r.length,
                "arrival_time": r.arrival_time,
                "lambda2_after_adding": lam,
            }
        )
    first = prob.robots[0]
    g = planner.graph(first)
    adj = (g.adjacency > 0).astype(float)
    vg_lambda2 = algebraic_connectivity(adj)
    used = sorted({v for r in plan.robots if r.radius == first.radius for v in r.vertex_ids})
    edges = {
        tuple(sorted(e))
        for r in plan.robots
        if r.radius == first.radius
        for e in zip(r.vertex_ids[:-1], r.vertex_ids[1:], strict=True)
    }
    idx = {v: i for i, v in enumerate(used)}
    w = np.zeros((len(used), len(used)))
    for a, b in edges:
        w[idx[a], idx[b]] = w[idx[b], idx[a]] = 1.0
    path_lambda2 = algebraic_connectivity(w) if len(used) > 1 else 0.0
    out: dict[str, Any] = {
        "scenario": plan.problem_name,
        "order": list(plan.order),
        "robots": rows,
        "visibility_graph": {"vertices": g.n_vertices, "edges": g.n_edges, "lambda2": vg_lambda2},
        "path_subgraph_lambda2": path_lambda2,
        "metrics": plan.metrics(),
        "orders_tried": plan.info.get("orders_tried", []),
        "reinserted": list(plan.info.get("reinserted", [])),
        "replanned_groups": [list(g) for g in plan.info.get("replanned_groups", [])],
        # later robots' starts that earlier robots avoided for good ("all": every one)
        "protected_starts": plan.info.get("protected_starts", []),
    }
    if plan.info.get("one_at_a_time"):  # no priority order kept the team connected
        out["one_at_a_time"] = True
    if plan.info.get("relay"):  # nor moving one robot at a time (planner.relay)
        out["relay_moves"] = plan.info["relay_moves"]
        out["relay_phases"] = plan.info["relay_phases"]
        out["relay_together"] = plan.info.get("relay_together", 0)
        if "relay_stops" in plan.info:
            out["relay_stops"] = plan.info["relay_stops"]
    if "first_plan_time" in plan.info:  # auto: when its first plan passed the check
        out["first_plan_time"] = plan.info["first_plan_time"]
    if "rounds_stopped" in plan.info:  # auto: why its neighbourhood rounds stopped
        out["rounds_stopped"] = plan.info["rounds_stopped"]
    if baseline is not None:
        off = baseline.makespan
        on = plan.makespan
        out["without_connectivity"] = {
            "order": list(baseline.order),
            "makespan": off,
            "sum_of_arrival_times": baseline.sum_of_arrival_times,
            "total_length": baseline.total_length,
            "min_lambda2": baseline.metrics()["min_lambda2"],
            # the paper's Equation (9): (case 1 - case 2) / case 1 * 100, case 1 = off
            "makespan_reduction_percent": (off - on) / off * 100.0 if off > 0 else 0.0,
        }
    return out


def format_report(rep: dict[str, Any]) -> str:
    """Plain-text table of :func:`plan_report`."""
    lines = [f"scenario {rep['scenario']}: planning order {' > '.join(rep['order'])}"]
    # the rounds re-plan robots of a one-at-a-time or relay plan like of any other
    improved = (
        " (its first plan; re-planned below)"
        if rep.get("reinserted") or rep.get("replanned_groups")
        else ""
    )
    if rep.get("one_at_a_time"):
        lines.append(
            "no priority order keeps the team connected: the robots move one at a time in "
            "this order, each leaving once the one before it has arrived, the others "
            "standing connected" + improved
        )
    if rep.get("relay_moves"):
        lines.append(
            "no priority order keeps the team connected, nor moving one robot at a time "
            f"straight to its goal: the team crawls in {rep['relay_moves']} relay moves (each "
            "robot along one edge, stopping at its end as a relay"
            + (
                f"; stops every {rep['relay_stops']:.3g} m along the edges"
                if rep.get("relay_stops")
                else ""
            )
            + f") made in {rep['relay_phases']} phase{'s' if rep['relay_phases'] != 1 else ''} "
            f"(the whole team at rest between them; {rep['relay_together']} moves made while "
            "another robot moves)" + improved
        )
    prot = rep.get("protected_starts")
    if prot == "all":
        lines.append("every later robot's start avoided for good by the robots before it")
    elif prot:
        lines.append("starts avoided for good by the robots before them: " + ", ".join(prot))
    if rep.get("reinserted"):
        lines.append(
            "then re-planned against everyone else's final motion (earlier arrival): "
            + ", ".join(rep["reinserted"])
        )
    if rep.get("replanned_groups"):
        lines.append(
            "then re-planned together (better score): "
            + "; ".join(", ".join(g) for g in rep["replanned_groups"])
        )
    if rep.get("rounds_stopped"):
        lines.append(f"(the neighbourhood rounds stopped: {ROUNDS_STOPPED[rep['rounds_stopped']]})")
    lines.append("")
    lines.append(
        f"{'robot':<8} {'path (vertex ids)':<34} {'distance [m]':>12} "
        f"{'arrival [s]':>11} {'λ2 added':>9}"
    )
    for r in rep["robots"]:
        path = " > ".join(str(v) for v in r["vertex_ids"])
        segs = " + ".join(f"{s:.2f}" for s in r["segments"])
        lines.append(
            f"{r['robot']:<8} {path:<34} {r['length']:>12.2f} "
            f"{r['arrival_time']:>11.2f} {r['lambda2_after_adding']:>9.3f}"
        )
        lines.append(f"{'':<8} segments: {segs}")
    m = rep["metrics"]
    vg = rep["visibility_graph"]
    lines += [
        "",
        f"visibility graph: {vg['vertices']} vertices, {vg['edges']} edges, "
        f"λ2 = {vg['lambda2']:.3f} (unweighted); planned-path subgraph λ2 = "
        f"{rep['path_subgraph_lambda2']:.3f}",
        f"total distance {m['total_length']:.2f} m, sum of arrival times "
        f"{m['sum_of_arrival_times']:.2f} s, makespan (total system task time) "
        f"{m['makespan']:.2f} s",
        f"min λ2 of the communication graph over the plan {m['min_lambda2']:.3f}, "
        f"min separation slack {m['min_separation_slack']:.3f} m, planned in "
        f"{m['planning_time']:.3f} s"
        + (
            f" (the first valid plan after {rep['first_plan_time']:.3f} s)"
            if "first_plan_time" in rep
            else ""
        ),
    ]
    off = rep.get("without_connectivity")
    if off:
        lines.append(
            f"connectivity maintenance off: order {' > '.join(off['order'])}, makespan "
            f"{off['makespan']:.2f} s, min λ2 {off['min_lambda2']:.3f}; Equation (9) "
            f"reduction (off - on) / off = {off['makespan_reduction_percent']:.1f} %"
        )
    return "\n".join(lines)
