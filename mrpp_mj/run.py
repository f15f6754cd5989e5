"""A whole mission: plan, build the world, execute headless, record the run directory.

Run directory (DESIGN.md, contract 3)::

    DIR/scenario.yaml     the resolved scenario
    DIR/plan.json         the executed plan: the last one (plan_0.json, plan_1.json, ... every
                          plan executed; a replan's file has its start_time and reason)
    DIR/trajectory.npz    t, pos, yaw, ref, names, monitor_t, lambda2
    DIR/events.jsonl      one JSON object per event
    DIR/summary.json      success, collisions, makespan, ...

``summary.json`` is written first (``"reason": "running"``) and rewritten at
the end; every file is replaced atomically, so a failed or interrupted run
still leaves a valid record saying what happened.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from mrpp_mj.executor import Executor, ExecutorSettings, RunResult
from mrpp_mj.records import EventLog, write_json_atomic, write_npz_atomic
from mrpp_mj.replan import Replan
from mrpp_mj.scenario import Scenario
from mrpp_mj.world import build_world
from planner.errors import PlanningFailed
from planner.plan import Plan
from planner.prioritized import PrioritizedPlanner

RUN_SCHEMA = "mrpp-mj/run/1"


@dataclass
class Mission:
    """Outcome of :func:`run_mission`.

    Attributes:
        success: the mission succeeded.
        reason: why it failed ("" on success).
        summary: the ``summary.json`` document.
        out: the run directory (None if not recorded).
        plan: the executed plan (None if planning failed).
        result: the executor's result (None if planning failed).
    """

    success: bool
    reason: str
    summary: dict[str, Any]
    out: Path | None
    plan: Plan | None
    result: RunResult | None


def _summary_stub(sc: Scenario, reason: str) -> dict[str, Any]:
    return {
        "schema": RUN_SCHEMA,
        "scenario": sc.name,
        "success": False,
        "reason": reason,
        "collisions": 0,
        "makespan": None,
        "planned_makespan": None,
        "min_lambda2": None,
        "time_disconnected": 0.0,
        "min_separation_slack": None,
        "max_tracking_error": None,
        "replans": 0,
        "real_time_factor": None,
        "wall_time": 0.0,
        "models": sorted({r.model for r in sc.problem.robots}),
    }


def run_mission(
    scenario: Scenario,
    out: str | Path | None = None,
    *,
    monitor: bool = True,
    order: Any = None,
    settings: ExecutorSettings | None = None,
    plan: Plan | None = None,
) -> Mission:
    """Plan (unless ``plan`` is given), simulate headless and record ``out``.

    Args:
        scenario: the scenario.
        out: run directory (created); None records nothing on disk.
        monitor: run the connectivity monitor.
        order: planning order override (see ``planner.order``).
        settings: executor settings.
        plan: execute this plan instead of planning.
    """
    t_start = time.perf_counter()
    out_dir = Path(out) if out is not None else None
    events = EventLog(out_dir / "events.jsonl" if out_dir is not None else None)
    summary = _summary_stub(scenario, "running")

    def save_summary() -> None:
        if out_dir is not None:
            write_json_atomic(out_dir / "summary.json", summary)

    try:
        if out_dir is not None:
            out_dir.mkdir(parents=True, exist_ok=True)
            scenario.dump(out_dir / "scenario.yaml")
            save_summary()
        if plan is None:
            planner = PrioritizedPlanner(scenario.problem, scenario.name)
            try:
                plan = planner.plan(order)
            except PlanningFailed as err:
                events.log(0.0, "plan_failed", reason=str(err))
                summary["reason"] = f"no plan: {err}"
                summary["wall_time"] = time.perf_counter() - t_start
                save_summary()
                return Mission(False, summary["reason"], summary, out_dir, None, None)
        if out_dir is not None:
            doc = plan.to_json(0.05)
            doc.update(success=True, start_time=0.0)
            write_json_atomic(out_dir / "plan_0.json", doc)
            write_json_atomic(out_dir / "plan.json", doc)
        events.log(
            0.0,
            "plan",
            index=0,
            order=list(plan.order),
            makespan=plan.makespan,
            planning_time=plan.planning_time,
        )
        world = build_world(scenario)
        ex = Executor(world, plan, replace(settings or ExecutorSettings(), monitor=monitor), events)

        def keep_plan(ex: Executor, rp: Replan) -> None:
            if out_dir is None:
                return
            i = len(ex.replans)
            doc = rp.plan.to_json(0.05)
            doc.update(
                success=True,
                start_time=rp.start_time,
                trigger_time=rp.trigger_time,
                reason=rp.reason,
                notes=rp.notes,
            )
            write_json_atomic(out_dir / f"plan_{i}.json", doc)
            write_json_atomic(out_dir / "plan.json", doc)

        ex.on_replan.append(keep_plan)
        events.log(0.0, "start", robots=list(scenario.problem.names))
        result: RunResult | None = None
        try:
            result = ex.run()
        finally:
            # even on an unexpected error, keep what was simulated
            if out_dir is not None:
                arrays = (result if result is not None else ex.finish()).arrays
                write_npz_atomic(out_dir / "trajectory.npz", **arrays)
        events.log(ex.time, "end", success=result.success, reason=result.reason)
        summary.update(result.summary)
        summary["planning_time"] = plan.planning_time
        summary["plan_metrics"] = plan.metrics()
        summary["monitor"] = monitor
        summary["wall_time"] = time.perf_counter() - t_start
        summary["simulation_wall_time"] = ex.wall_time
        save_summary()
        return Mission(result.success, result.reason, summary, out_dir, plan, result)
    except BaseException as err:
        if summary["reason"] == "running":
            summary["reason"] = (
                "interrupted" if isinstance(err, KeyboardInterrupt) else f"error: {err}"
            )
            summary["wall_time"] = time.perf_counter() - t_start
            save_summary()
        raise
    finally:
        events.close()
