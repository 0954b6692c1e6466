"""Study columns of wrench-space quality, the 2-D sweep figures, the quality scatter and robust cases in a study.

Every figure number is read back from the artists and compared with the rows read by plain sqlite3 (independent
of ResultStore); the quality columns are compared with :func:`graspopt.analysis.analyze` of the stored design.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import sqlite3
import tomllib
from pathlib import Path

import numpy as np
import pytest

from graspopt import cli
from graspopt.batch import DATABASE_NAME, ResultStore, export_csv, run_study
from graspopt.study import load_study, plan_study

# Three fingers on an ellipse, finger 0 frictionless (its own coefficient differs from the others').
PROBLEM = """
name = "quality-test"
[object]
shape = "ellipse"
semi_axes = [0.05, 0.03]
[load]
force = [0.0, -2.0]
[finger_defaults]
friction = 0.5
tip_radius = 0.01
stiffness = { init = [500.0, 500.0], min = [100.0, 100.0], max = [2000.0, 2000.0] }
force = { init = [-3.0, 0.0], min = [-10.0, -5.0], max = [-0.1, 5.0] }
[[fingers]]
mode = "sliding"
location = { init = 1.6, min = 0.8, max = 2.4 }
[[fingers]]
location = { init = 3.7, min = 3.0, max = 4.4 }
[[fingers]]
friction = 0.2
location = { init = 5.8, min = 5.1, max = 6.5 }
[constraints]
stiffness_budget = 3000.0
[solver]
multistart = 1
"""

# a 2 x 3 grid, one start per case, one mode
GRID = """
[study]
name = "grid"
multistart = 1
[[study.parameters]]
path = "fingers[1].friction"
values = [0.3, 0.8]
[[study.parameters]]
path = "object.semi_axes[1]"
values = [0.025, 0.03, 0.035]
"""


def sqlite_rows(directory: Path) -> list[dict]:
    conn = sqlite3.connect(directory / DATABASE_NAME)
    conn.row_factory = sqlite3.Row
    try:
        return [dict(r) for r in conn.execute("SELECT * FROM cases ORDER BY case_index")]
    finally:
        conn.close()


@pytest.fixture(scope="module")
def grid_study(tmp_path_factory):
    path = tmp_path_factory.mktemp("grid") / "grid.toml"
    path.write_text(PROBLEM + GRID, encoding="utf-8")
    out = tmp_path_factory.mktemp("grid-out")
    assert cli.main(["batch", str(path), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    return load_study(path), out, sqlite_rows(out)


# ------------------------------------------------------------------------------------------------ quality columns

def test_quality_columns_are_those_of_analyze_with_each_fingers_friction(grid_study):
    from graspopt.analysis import analyze
    from graspopt.result import SolveResult

    plan, out, rows = grid_study
    assert len(rows) == 6 and all(r["success"] == 1 for r in rows)
    for row in rows:
        result = SolveResult.from_dict(json.loads(row["result"]))
        # the per-finger coefficients reached the contacts: finger 0 slides, finger 2 has its own 0.2
        params = json.loads(row["params"])
        assert [c.friction for c in result.contacts][1:] == [params["fingers[1].friction"], 0.2]
        report = analyze(result.contacts, result.problem.load,
                         characteristic_length=result.characteristic_length)
        assert row["force_closure"] == int(report.quality.force_closure)
        assert row["epsilon_l1"] == pytest.approx(report.quality.epsilon_l1, rel=1e-12, abs=0)
        assert row["epsilon_linf"] == pytest.approx(report.quality.epsilon_linf, rel=1e-12, abs=0)
        assert row["worst_case_min_eigenvalue"] is None  # not a robust problem
    # the coefficient matters: the two friction values give different Q1 at the same semi-axis
    by = {(json.loads(r["params"])["fingers[1].friction"], json.loads(r["params"])["object.semi_axes[1]"]):
          r["epsilon_l1"] for r in rows}
    assert all(by[(0.3, b)] != by[(0.8, b)] for b in (0.025, 0.03, 0.035))
    with ResultStore(out / DATABASE_NAME, readonly=True) as store:
        stored = store.rows()
    for a, b in zip(stored, rows, strict=True):
        assert a["id"] == b["id"]
        for name in ("force_closure", "epsilon_l1", "epsilon_linf", "worst_case_min_eigenvalue"):
            assert a[name] == b[name]


def test_csv_has_the_quality_columns(grid_study, tmp_path):
    _, out, rows = grid_study
    target = export_csv(out, tmp_path / "cases.csv")
    with open(target, newline="", encoding="utf-8") as handle:
        records = list(csv.DictReader(handle))
    by_id = {r["id"]: r for r in rows}
    for record in records:
        row = by_id[record["id"]]
        assert record["force_closure"] == str(row["force_closure"])
        assert float(record["epsilon_l1"]) == row["epsilon_l1"] and float(record["epsilon_linf"]) == row["epsilon_linf"]
        assert record["worst_case_min_eigenvalue"] == ""


def test_a_version_2_database_gets_the_quality_columns(grid_study, tmp_path):
    """A store written before the quality columns: read-only it reads them as None; a run adds them (NULL in the
    old rows) and fills them for the new cases."""
    plan, out, ref = grid_study
    database = tmp_path / DATABASE_NAME
    shutil.copy(out / DATABASE_NAME, database)
    conn = sqlite3.connect(database)
    for column in ("worst_case_min_eigenvalue", "force_closure", "epsilon_l1", "epsilon_linf"):
        conn.execute(f"ALTER TABLE cases DROP COLUMN {column}")
    old = [r["id"] for r in ref[:2]]
    conn.execute("DELETE FROM cases WHERE id NOT IN (?, ?)", old)
    conn.commit()
    conn.close()
    with ResultStore(database, readonly=True) as store:
        assert [r["epsilon_l1"] for r in store.rows()] == [None, None]
    summary = run_study(plan, out=tmp_path, workers=1, quiet=True)
    assert (summary.skipped, summary.stored, summary.exit_status) == (2, 4, 0)
    by_id = {r["id"]: r for r in sqlite_rows(tmp_path)}
    for row in ref:
        got = by_id[row["id"]]
        if row["id"] in old:
            assert got["force_closure"] is None and got["epsilon_l1"] is None
        else:
            assert got["force_closure"] == row["force_closure"]
            assert got["epsilon_l1"] == pytest.approx(row["epsilon_l1"], rel=1e-9)
    with ResultStore(database, readonly=True) as store:
        assert store.meta()["schema_version"] == 3


# ------------------------------------------------------------------------------------------------ 2-D sweeps

def test_grid_study_draws_heat_map_cells_equal_to_the_stored_values(grid_study, tmp_path, monkeypatch):
    import graspopt.plot as plot

    plan, out, rows = grid_study
    assert sorted(p.name for p in out.glob("*.png")) == [
        "quality_scatter.png", "sweep_grid_fingers_1_.friction_object.semi_axes_1.png",
        "sweep_lines_fingers_1_.friction_object.semi_axes_1.png"]
    assert not list(out.glob("sweep_fingers*.png"))  # no band folding the other parameter
    drawn = []
    real = plot.plot_sweep_grid
    monkeypatch.setattr(plot, "plot_sweep_grid",
                        lambda *a, **k: drawn.append((k["kind"], real(*a, **k))) or drawn[-1][1])
    shutil.copy(out / DATABASE_NAME, tmp_path / DATABASE_NAME)
    study_file = tmp_path / "grid.toml"
    study_file.write_text(PROBLEM + GRID, encoding="utf-8")
    assert cli.main(["batch", str(study_file), "--out", str(tmp_path), "--quiet"]) == 0  # all stored
    kinds = dict(drawn)
    # by hand: x = fingers[1].friction (0.3, 0.8), y = semi-axis (0.025, 0.03, 0.035); one case per cell
    xs, ys = [0.3, 0.8], [0.025, 0.03, 0.035]
    expected = np.full((3, 2), np.nan)
    for r in rows:
        p = json.loads(r["params"])
        expected[ys.index(p["object.semi_axes[1]"]), xs.index(p["fingers[1].friction"])] = r["min_eigenvalue"]
    assert np.all(np.isfinite(expected))
    heat = kinds["heatmap"]
    [mesh] = [c for ax in heat.axes for c in ax.collections if c.get_gid() == "sweep-grid-as_given"]
    cells = np.asarray(mesh.get_array()).reshape(3, 2)
    assert np.array_equal(cells, expected)
    assert heat.axes[0].get_xlabel().startswith("fingers[1].friction")
    lines = {ln.get_gid(): ln for ax in kinds["lines"].axes for ln in ax.get_lines() if ln.get_gid()}
    for i, y in enumerate(ys):
        line = lines[f"sweep-as_given-{i}"]
        assert list(line.get_xdata()) == xs and list(line.get_ydata()) == list(expected[i])
        assert f"= {y:g}" in line.get_label()


def test_one_parameter_study_draws_the_band_with_modes_that_have_data(tmp_path, monkeypatch):
    import graspopt.plot as plot

    raw = tomllib.loads(PROBLEM)
    plan = plan_study(raw, study={"name": "one", "modes": ["as_given", "rolling"], "multistart": 1,
                                  "parameters": [{"path": "load.force[1]", "values": [-1.0, -2.0]}]})
    run_study(plan, out=tmp_path, workers=1, quiet=True)
    rows = sqlite_rows(tmp_path)
    from graspopt.cli_study import write_sweep_figures
    from graspopt.study_store import ResultStore as Store

    # the "rolling" mode of this problem: make its rows unsuccessful, so it has no data
    with Store(tmp_path / DATABASE_NAME, readonly=True) as store:
        stored = [dict(r, success=0) if r["mode"] == "rolling" else r for r in store.rows()]
    drawn = []
    real = plot.plot_sweep
    monkeypatch.setattr(plot, "plot_sweep", lambda *a, **k: drawn.append(real(*a, **k)) or drawn[-1])
    files = write_sweep_figures(plan, stored, tmp_path)
    assert sorted(f.name for f in files) == ["quality_scatter.png", "sweep_load.force_1.png"]
    [fig] = drawn
    lines = {ln.get_gid(): ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid()}
    assert set(lines) == {"sweep-as_given"}
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert not any("rolling" in t for t in legend)
    expected = {json.loads(r["params"])["load.force[1]"]: r["min_eigenvalue"] for r in rows
                if r["mode"] == "as_given"}
    line = lines["sweep-as_given"]
    assert list(line.get_xdata()) == [-2.0, -1.0]
    assert list(line.get_ydata()) == [expected[-2.0], expected[-1.0]]


# ------------------------------------------------------------------------------------------------ quality scatter

def _offsets(fig) -> dict[str, list[tuple[float, float]]]:
    return {c.get_gid(): [tuple(map(float, xy)) for xy in c.get_offsets()]
            for ax in fig.axes for c in ax.collections if (c.get_gid() or "").startswith("quality-")}


def test_quality_scatter_points_are_the_stored_rows(grid_study):
    from graspopt.plot import plot_quality_scatter

    _, out, rows = grid_study
    with ResultStore(out / DATABASE_NAME, readonly=True) as store:
        fig = plot_quality_scatter(store.rows())
    got = _offsets(fig)
    # every case of this study succeeds, is stable and in force closure (checked from the raw rows)
    assert all(r["success"] == r["stable"] == r["force_closure"] == 1 for r in rows)
    assert set(got) == {"quality-stable-closure"}
    assert sorted(got["quality-stable-closure"]) == sorted((r["epsilon_l1"], r["min_eigenvalue"]) for r in rows)
    fig = plot_quality_scatter([dict(r) for r in rows], metric="epsilon_linf")
    assert sorted(_offsets(fig)["quality-stable-closure"]) == sorted(
        (r["epsilon_linf"], r["min_eigenvalue"]) for r in rows)


def test_quality_scatter_marks_disagreement_and_failures():
    from graspopt.model import GraspInputError
    from graspopt.plot import plot_quality_scatter

    def row(success, stable, closure, eps, lam):
        return {"success": success, "stable": stable, "force_closure": closure, "epsilon_l1": eps,
                "min_eigenvalue": lam}

    rows = [row(1, 1, 1, 0.3, 900.0), row(1, 1, 0, 0.0, 450.0), row(1, 1, 0, 0.0, 120.0),
            row(1, 0, 1, 0.2, -15.0), row(1, 0, 0, 0.0, -3.0), row(0, 0, 1, 0.1, 50.0),
            row(0, None, None, None, None)]
    fig = plot_quality_scatter(rows)
    got = _offsets(fig)
    assert got == {"quality-stable-closure": [(0.3, 900.0)], "quality-stable-no-closure": [(0.0, 450.0), (0.0, 120.0)],
                   "quality-unstable-closure": [(0.2, -15.0)], "quality-unstable-no-closure": [(0.0, -3.0)],
                   "quality-failed": [(0.1, 50.0)]}
    [note] = [t for t in fig.axes[0].texts if t.get_gid() == "quality-disagreement"]
    assert note.get_text() == ("measures disagree: 2 stable but not force closure, 1 force closure but not stable; "
                               "1 cases without a point")
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "stable, NOT force closure (2)" in legend and "solve unsuccessful (1)" in legend
    markers = {c.get_gid(): c.get_paths()[0].vertices.shape for c in fig.axes[0].collections if c.get_gid()}
    assert len(set(markers.values())) > 1  # the classes differ by marker, not colour alone
    # the plot contract: the caller's axes, the Figure returned
    from matplotlib.figure import Figure

    own = Figure()
    ax = own.add_subplot()
    assert plot_quality_scatter(rows, ax=ax) is own and not own.texts
    with pytest.raises(GraspInputError, match="metric"):
        plot_quality_scatter(rows, metric="q1")
    with pytest.raises(GraspInputError, match="rows"):
        plot_quality_scatter({"a": 1})
    assert math.isfinite(sum(x for x, _ in got["quality-stable-closure"]))


# ------------------------------------------------------------------------------------------------ robust cases

def test_a_robust_case_is_solved_by_the_dispatcher():
    """A study of a problem with [robust]: each case is the worst-case design of graspopt.solve (the dispatcher),
    not the nominal optimum; its guaranteed worst case is stored."""
    import graspopt
    from graspopt.batch import run_chunk

    root = Path(__file__).parents[1]
    raw = tomllib.loads((root / "problems" / "robust_top_heavy.toml").read_text(encoding="utf-8"))
    raw["robust"] = {"tolerances": {"stiffness_x": "5%", "stiffness_y": "5%"}, "n_samples": 200}
    plan = plan_study(raw, study={"multistart": 1, "parameters": [{"path": "load.force[1]", "values": [-19.62]}]})
    [row] = run_chunk({"problem": plan.problem, "multistart": 1}, [plan.cases[0].to_dict()])
    problem = plan.problem_for(plan.cases[0])
    assert problem.robust is not None
    direct = graspopt.solve(problem, multistart=1)
    assert direct.robust is not None
    assert row["status"] == direct.status and row["success"] == 1
    assert row["worst_case_min_eigenvalue"] == pytest.approx(direct.robust.worst_case_min_eigenvalue, rel=1e-9)
    assert row["min_eigenvalue"] == pytest.approx(direct.min_eigenvalue, rel=1e-9)
    # the nominal optimum of the same problem is another design: a larger nominal, a smaller worst case
    nominal = graspopt.optimize.solve(problem.replace(robust=None), multistart=1)
    assert nominal.min_eigenvalue > row["min_eigenvalue"] + 1.0
    assert row["worst_case_min_eigenvalue"] < row["min_eigenvalue"]


# ------------------------------------------------------------------------------------------------ batch --out

def test_batch_out_is_validated_before_any_case_runs(tmp_path, capsys, monkeypatch):
    from graspopt import cli as cli_module
    from graspopt import study_worker

    def forbidden(*args, **kwargs):
        raise AssertionError("a case ran before --out was validated")

    monkeypatch.setattr(study_worker, "run_chunk", forbidden)
    monkeypatch.setattr("graspopt.study_runner.run_study", forbidden)
    monkeypatch.setattr("graspopt.cli_study.run_study", forbidden)
    study_file = tmp_path / "grid.toml"
    study_file.write_text(PROBLEM + GRID, encoding="utf-8")
    a_file = tmp_path / "a_file"
    a_file.write_text("keep me\n")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    cases = {
        str(a_file): "exists and is not a folder",
        str(a_file / "below"): "is a file, not a folder",
        str(dangling): "which does not exist",
        str(tmp_path / ("x" * 300)): "more than a file system allows",
    }
    for out, fragment in cases.items():
        status = cli_module.main(["batch", str(study_file), "--out", out])
        err = capsys.readouterr().err
        assert status == 2, (out, err)
        assert f"--out {out}" in err and fragment in err and "Traceback" not in err, err
    assert cli_module.main(["batch", str(study_file), "--out", ""]) == 2
    assert a_file.read_text() == "keep me\n" and not (tmp_path / "nowhere").exists()
    # the function is the io layer's, and still importable from graspopt.cli
    from graspopt.results_io import OutDirError, check_out_dir

    with pytest.raises(OutDirError, match="exists and is not a folder"):
        check_out_dir(a_file)
    with pytest.raises(cli_module.CommandError):
        cli_module.check_out_dir(a_file)


def test_quality_scatter_layout_legend_and_note_inside_the_figure():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from graspopt.plot import plot_quality_scatter

    rows = [{"success": 1, "stable": int(lam > 0), "force_closure": int(q > 0), "epsilon_l1": q,
             "min_eigenvalue": lam} for q, lam in ((0.0, 1.0e4), (0.31, 250.0), (0.12, -40.0), (0.0, -3.0))]
    fig = plot_quality_scatter(rows)
    FigureCanvasAgg(fig)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    ax = fig.axes[0]
    for axis in (ax.xaxis, ax.yaxis):
        boxes = [t.get_window_extent(renderer) for t in axis.get_ticklabels() if t.get_visible() and t.get_text()]
        for i, first in enumerate(boxes):
            for second in boxes[i + 1:]:
                inter = first.intersection(first, second)
                assert inter is None or inter.width * inter.height <= 1.0
    [note] = [t for t in ax.texts if t.get_gid() == "quality-disagreement"]
    for box in (ax.get_legend().get_window_extent(renderer), note.get_window_extent(renderer)):
        assert page.x0 - 1 <= box.x0 and box.x1 <= page.x1 + 1 and page.y0 - 1 <= box.y0 and box.y1 <= page.y1 + 1
    assert "(N/m)" in ax.get_ylabel() and "dimensionless" in ax.get_xlabel()


# ------------------------------------------------------------------------------------------------ sweep_grid

@pytest.fixture(scope="module")
def grid_plan():
    raw = tomllib.loads(PROBLEM)
    return plan_study(raw, study={"modes": ["as_given", "sliding"], "parameters": [
        {"path": "load.force[1]", "values": [-1.0, -3.0, -2.0]},
        {"path": "finger_defaults.friction", "values": [0.6, 0.3]}]})


def test_sweep_grid_cells_are_each_cases_value(grid_plan):
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from graspopt.batch import sweep_grid, sweep_series

    plan = grid_plan
    n = len(plan.cases)

    @settings(max_examples=60, deadline=None)
    @given(st.lists(st.tuples(st.booleans(), st.floats(-1e4, 1e4, allow_nan=False)), min_size=n, max_size=n))
    def check(outcomes):
        rows = [{"id": c.id, "mode": c.mode, "params": c.params, "success": int(ok), "min_eigenvalue": lam,
                 "starts_min": lam, "starts_max": lam} for c, (ok, lam) in zip(plan.cases, outcomes, strict=True)]
        rows.append({"id": "not-of-this-plan", "mode": "as_given", "params": plan.cases[0].params, "success": 1,
                     "min_eigenvalue": 1e9})
        grid = sweep_grid(plan, rows)
        assert grid.x_path == "load.force[1]" and grid.y_path == "finger_defaults.friction"
        assert grid.x == (-3.0, -2.0, -1.0) and grid.y == (0.3, 0.6)
        for c, (ok, lam) in zip(plan.cases, outcomes, strict=True):
            i, j = grid.y.index(c.params["finger_defaults.friction"]), grid.x.index(c.params["load.force[1]"])
            cell = grid.values[c.mode][i][j]
            assert cell == lam if ok else math.isnan(cell)
        # the 1-D series of the same rows folds the other parameter in: the best over it at each x
        xs, best, _, _ = sweep_series(plan, rows)["load.force[1]"]["as_given"]
        for j, x in enumerate(xs):
            assert x == grid.x[j]
            column = [grid.values["as_given"][i][j] for i in range(2)]
            finite = [v for v in column if not math.isnan(v)]
            assert best[j] == max(finite) if finite else math.isnan(best[j])

    check()


def test_sweep_grid_only_for_two_varied_numeric_parameters_in_a_grid():
    from graspopt.batch import sweep_grid

    raw = tomllib.loads(PROBLEM)
    one = plan_study(raw, study={"parameters": [{"path": "load.force[1]", "values": [-1.0, -2.0]},
                                                {"path": "finger_defaults.friction", "values": [0.4]}]})
    zipped = plan_study(raw, study={"combine": "zip", "parameters": [
        {"path": "load.force[1]", "values": [-1.0, -2.0]}, {"path": "finger_defaults.friction", "values": [0.3, 0.6]}]})
    three = plan_study(raw, study={"parameters": [
        {"path": "load.force[1]", "values": [-1.0, -2.0]}, {"path": "finger_defaults.friction", "values": [0.3, 0.6]},
        {"path": "finger_defaults.tip_radius", "values": [0.01, 0.02]}]})
    modes = plan_study(raw, study={"parameters": [
        {"path": "load.force[1]", "values": [-1.0, -2.0]},
        {"path": "fingers[1].mode", "values": ["rolling", "sliding"]}]})
    for plan in (one, zipped, three, modes):
        assert sweep_grid(plan, []) is None
