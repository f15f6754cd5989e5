"""What the figures show: every start and goal named, above everything it could hide under."""

import pytest

pytest.importorskip("matplotlib")

from matplotlib.patches import Circle

from mrpp_mj import figures
from mrpp_mj.scenario import load_scenario
from planner.prioritized import PrioritizedPlanner


@pytest.fixture
def drawn(monkeypatch):
    """The figure a drawing function saves, kept open instead of written."""
    kept = []
    monkeypatch.setattr(figures, "_save", lambda fig, path: kept.append(fig))
    return kept


def test_plan_figure_names_each_start_and_goal_above_the_discs(drawn):
    sc = load_scenario("paper-s2")
    planner = PrioritizedPlanner(sc.problem, sc.name)
    plan = planner.plan()
    figures.plan_figure(planner, plan, "unused.png")
    (ax,) = drawn[0].axes
    discs = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(discs) == 2 * len(plan.robots)
    texts = {}
    for t in ax.texts:
        texts.setdefault(t.get_text(), []).append(t)
    top = max(d.get_zorder() for d in discs)
    g = planner.graph(sc.problem.robots[0])
    for spec in sc.problem.robots:
        labels = texts[spec.name]
        assert sorted(tuple(t.xy) for t in labels) == sorted([spec.start, spec.goal])
        assert all(t.get_zorder() > top for t in labels)
        # the start and goal are vertices too: their ids are not hidden under the discs
        for which in ("start", "goal"):
            (vid,) = texts[str(g.vertex(which, spec.name))]
            assert vid.get_zorder() > top
    # each robot's discs are ringed in its path's colour, so start, goal and path pair up
    paths = [ln for ln in ax.lines if ":" in ln.get_label()]
    lines = {ln.get_label().split(":")[0]: ln.get_color() for ln in paths}
    for spec in sc.problem.robots:
        rings = [d.get_edgecolor() for d in discs if tuple(d.center) in (spec.start, spec.goal)]
        assert len(rings) == 2
        assert all(tuple(r[:3]) == tuple(lines[spec.name][:3]) for r in rings)


def test_plan_figure_marks_where_each_robot_stops_on_the_way(drawn):
    """Segments are rest to rest: every waypoint between a robot's start and goal is a
    stop, marked in its path's colour (relay stops along an edge, detour vertices and
    corners alike; the first two are not vertices of the graph drawn)."""
    sc = load_scenario("paper-s1")
    planner = PrioritizedPlanner(sc.problem, sc.name)
    plan = planner.plan()
    figures.plan_figure(planner, plan, "unused.png")
    (ax,) = drawn[0].axes
    paths = {ln.get_label().split(":")[0]: ln for ln in ax.lines if ":" in ln.get_label()}
    marks = [ln for ln in ax.lines if ln.get_marker() == "o"]
    for r in plan.robots:
        mine = [m for m in marks if m.get_color() == paths[r.name].get_color()]
        assert len(mine) == 1
        stops = list(zip(*mine[0].get_data(), strict=True))
        assert stops == [tuple(p) for p in r.waypoints[1:-1]]
        assert mine[0].get_zorder() > paths[r.name].get_zorder()  # drawn over its path
    assert any(len(r.waypoints) > 2 for r in plan.robots)  # some robot does stop
