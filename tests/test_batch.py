"""Batch runs (graspopt.batch and the study_* modules): local pool and Dask give the same rows, a killed or
interrupted run resumes to the same values, failures and dead workers are recorded without stopping the study, the
lock, damaged databases, export, figures. Faults are injected by tests/batch_faults.py."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import batch_faults
import pytest

from graspopt import cli, study_worker
from graspopt.batch import (
    DATABASE_NAME,
    FAILED,
    FINISHED_STATUSES,
    INVALID,
    BatchError,
    ResultStore,
    StoreMismatchError,
    StudyBusyError,
    StudyLock,
    export_csv,
    run_chunk,
    run_study,
    sweep_series,
)
from graspopt.study import load_study, plan_study
from graspopt.study_progress import Progress

# Three fingers on an ellipse under a 2 N load, finger 0 frictionless: "as_given" and "sliding" are two NLP
# structures. 4 friction values x 3 semi-axes x 2 modes = 24 cases, 2 starts each.
PROBLEM = """
name = "batch-test"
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
location = { init = 5.8, min = 5.1, max = 6.5 }
[constraints]
stiffness_budget = 3000.0
[solver]
multistart = 1
"""

STUDY = """
[study]
name = "sweep"
modes = ["as_given", "sliding"]
multistart = 2
[[study.parameters]]
path = "finger_defaults.friction"
linspace = [0.2, 1.0, 4]
[[study.parameters]]
path = "object.semi_axes[1]"
values = [0.025, 0.03, 0.035]
"""

# A command-line run in a subprocess whose every case first sleeps 0.2 s (keeps the run busy while it is killed).
DRIVER = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import batch_faults; "
          "batch_faults.install(slow='*', seconds=0.2); from graspopt.cli import main; sys.exit(main(sys.argv[1:]))")
N_CASES = 24


def rel_close(a, b, rtol=1e-9):
    if a is None or b is None:
        return a is b
    return abs(a - b) <= rtol * max(abs(a), abs(b), 1e-300)


def db_rows(directory: Path) -> dict[str, dict]:
    """The stored rows read with plain sqlite3 (independent of ResultStore)."""
    conn = sqlite3.connect(directory / DATABASE_NAME)
    conn.row_factory = sqlite3.Row
    try:
        rows = [dict(r) for r in conn.execute("SELECT * FROM cases")]
        ids = [r["id"] for r in rows]
        assert len(ids) == len(set(ids))
        return {r["id"]: r for r in rows}
    finally:
        conn.close()


def db_runs(directory: Path) -> list[dict]:
    conn = sqlite3.connect(directory / DATABASE_NAME)
    conn.row_factory = sqlite3.Row
    try:
        return [dict(r) for r in conn.execute("SELECT * FROM runs ORDER BY id")]
    finally:
        conn.close()


def assert_same_rows(rows, reference, ids=None):
    ids = set(reference) if ids is None else set(ids)
    assert set(rows) >= ids
    for i in ids:
        a, b = rows[i], reference[i]
        assert a["status"] == b["status"], i
        assert a["mode"] == b["mode"] and json.loads(a["params"]) == json.loads(b["params"])
        assert rel_close(a["min_eigenvalue"], b["min_eigenvalue"]), (i, a["min_eigenvalue"], b["min_eigenvalue"])
        assert a["n_starts"] == b["n_starts"] == 2


@pytest.fixture(scope="module")
def study_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("study") / "sweep.toml"
    path.write_text(PROBLEM + STUDY, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def reference(study_file, tmp_path_factory):
    """An uninterrupted run on the local pool (2 workers)."""
    plan = load_study(study_file)
    out = tmp_path_factory.mktemp("reference")
    summary = run_study(plan, out=out, workers=2, quiet=True)
    return plan, summary, db_rows(out), out


_alive = batch_faults.process_alive


def start_driver(args):
    return subprocess.Popen([sys.executable, "-c", DRIVER, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def wait_for_rows(directory: Path, n: int, proc, timeout: float = 60.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, f"the run ended early with status {proc.returncode}"
        if (directory / DATABASE_NAME).is_file():
            try:
                conn = sqlite3.connect(directory / DATABASE_NAME, timeout=5)
                count = conn.execute("SELECT count(*) FROM cases").fetchone()[0]
                conn.close()
            except sqlite3.OperationalError:  # the table is being created
                count = 0
            if count >= n:
                return count
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} rows after {timeout} s")


# ----------------------------------------------------------------------------------------------------- the run

def test_local_pool_stores_every_case(reference):
    plan, summary, rows, out = reference
    assert len(plan.cases) == N_CASES
    assert (summary.planned, summary.stored, summary.skipped, summary.failed) == (N_CASES, N_CASES, 0, 0)
    assert summary.exit_status == 0 and not summary.interrupted
    assert set(rows) == {c.id for c in plan.cases}
    for case in plan.cases:
        row = rows[case.id]
        assert row["status"] in FINISHED_STATUSES and row["status"] != INVALID
        assert json.loads(row["params"]) == case.params and row["mode"] == case.mode
        assert row["case_index"] == case.index and row["attempts"] == 1
        assert row["case_time"] > 0 and row["finished_at"] >= row["started_at"] > 0
        assert row["worker"].count(":") == 1
    assert sum(r["success"] for r in rows.values()) == N_CASES  # every case of this study solves
    with ResultStore(out / DATABASE_NAME, readonly=True) as store:
        meta = store.meta()
        mode = store.conn.execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"
    assert meta["problem"] == plan.problem and "study" not in meta["problem"]
    assert meta["study"]["name"] == "sweep" and meta["multistart"] == 2
    assert meta["versions"]["casadi"] and meta["versions"]["graspopt"]
    assert meta["fingerprint"] == plan.fingerprint() and meta["created"]
    assert [r["outcome"] for r in db_runs(out)] == ["completed"]
    assert not list(out.glob("*.png"))  # the library run draws nothing (the CLI asks graspopt.plot)
    assert not list(out.glob(".*.tmp"))


def test_study_summary_repr_and_html_show_the_counts(reference):
    import re

    _, summary, _, _ = reference
    text = repr(summary)
    assert len(text) < 200 and f"{summary.stored}/{summary.planned} cases stored" in text
    page = summary._repr_html_()
    cells = dict(re.findall(r"<tr><td>([^<]*)</td><td>([^<]*)</td></tr>", page))
    assert cells["planned"] == str(summary.planned) and cells["stored"] == str(summary.stored)
    assert cells["failed_total"] == str(summary.failed_total) and cells["database"] == str(summary.database)


def test_stored_results_are_those_of_bare_solves(reference):
    """The batch's values are those of solving each case's problem directly (same starts), and the stored
    solution is the solution of that case (its substituted values reached the solver)."""
    from graspopt.optimize import solve
    from graspopt.result import SolveResult

    plan, _, rows, _ = reference
    for case in (plan.cases[0], plan.cases[7], plan.cases[13], plan.cases[23]):
        direct = solve(plan.problem_for(case), multistart=2)
        row = rows[case.id]
        assert row["status"] == direct.status
        assert rel_close(row["min_eigenvalue"], direct.min_eigenvalue)
        stored = SolveResult.from_dict(json.loads(row["result"]))
        assert stored.min_eigenvalue == row["min_eigenvalue"]
        assert [c.friction for c in stored.contacts][1:] == [case.params["finger_defaults.friction"]] * 2
        assert stored.problem.shape.semi_axes[1] == case.params["object.semi_axes[1]"]
        assert [f.mode for f in stored.problem.fingers][0] == "sliding"
        assert rel_close(row["starts_max"], max(stored.multistart.values))
        assert rel_close(row["starts_max"], row["min_eigenvalue"])


def test_each_worker_builds_the_nlp_once_per_structure(reference):
    plan, _, rows, _ = reference
    seen: dict[tuple[str, str], list[dict]] = {}
    for row in rows.values():
        seen.setdefault((row["worker"], row["mode"]), []).append(row)
    for (worker, mode), group in seen.items():
        built = [r for r in group if r["build_time"] > 0]
        assert len(built) == 1, (worker, mode, len(built))
        assert built[0]["started_at"] == min(r["started_at"] for r in group)
    assert sum(r["build_time"] > 0 for r in rows.values()) == len(seen) <= 2 * 2  # workers x structures


def test_dask_cluster_gives_identical_rows(reference, tmp_path):
    """A Dask LocalCluster started here on loopback, used through its scheduler address (--scheduler)."""
    from distributed import LocalCluster

    plan, _, ref_rows, _ = reference
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=":0") as cluster:
        summary = run_study(plan, out=tmp_path, scheduler=cluster.scheduler_address, quiet=True)
    assert summary.exit_status == 0 and summary.stored == N_CASES and not summary.warnings
    assert summary.backend.startswith(f"Dask scheduler {cluster.scheduler_address}, 2 worker threads")
    rows = db_rows(tmp_path)
    assert set(rows) == set(ref_rows)
    assert_same_rows(rows, ref_rows)
    assert len({r["worker"] for r in rows.values()}) <= 2


def test_dask_local_from_the_command_line(study_file, reference, tmp_path, capsys):
    _, _, ref_rows, _ = reference
    assert cli.main(["batch", str(study_file), "--out", str(tmp_path), "--dask-local", "2", "--no-plots"]) == 0
    assert "Dask LocalCluster on 127.0.0.1 (2 worker processes)" in capsys.readouterr().out
    rows = db_rows(tmp_path)
    assert set(rows) == set(ref_rows)
    assert_same_rows(rows, ref_rows)


def test_resume_skips_stored_cases(reference, tmp_path):
    plan, _, ref_rows, ref_dir = reference
    shutil.copy(ref_dir / DATABASE_NAME, tmp_path / DATABASE_NAME)
    summary = run_study(plan, out=tmp_path, workers=1, quiet=True)
    assert (summary.skipped, summary.stored, summary.run) == (N_CASES, 0, 0)
    assert summary.exit_status == 0
    # a larger sweep of the same problem only runs the new cases
    bigger = plan_study({**plan.problem, "study": None}, study={
        "name": "sweep", "modes": ["as_given", "sliding"], "multistart": 2,
        "parameters": [{"path": "finger_defaults.friction", "linspace": [0.2, 1.0, 4]},
                       {"path": "object.semi_axes[1]", "values": [0.025, 0.03, 0.035, 0.04]}]})
    summary = run_study(bigger, out=tmp_path, workers=2, quiet=True)
    assert (summary.skipped, summary.stored) == (N_CASES, 8)
    rows = db_rows(tmp_path)
    assert len(rows) == 32
    assert_same_rows(rows, ref_rows)


def test_sigkill_mid_run_loses_only_cases_in_flight(study_file, reference, tmp_path):
    plan, _, ref_rows, _ = reference
    out = tmp_path / "killed"
    proc = start_driver(["batch", str(study_file), "--out", str(out), "--workers", "2", "--chunk-size", "2"])
    try:
        wait_for_rows(out, 4, proc)
        # a second run on the same folder while the first holds it is refused
        with pytest.raises(StudyBusyError, match=r"another graspopt batch run is using .* \(pid \d+"):
            run_study(plan, out=out, workers=1, quiet=True)
    finally:
        proc.kill()  # SIGKILL to the coordinating process
        proc.wait()
        before = db_rows(out) if (out / DATABASE_NAME).is_file() else {}
        # its workers notice and exit (no orphans left solving)
        workers = {int(r["worker"].rsplit(":", 1)[1]) for r in before.values()}
        deadline = time.monotonic() + 20
        while workers and time.monotonic() < deadline:
            workers = {pid for pid in workers if _alive(pid)}
            time.sleep(0.1)
        with contextlib.suppress(ProcessLookupError):  # whatever is left of the run's process group
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=60)
    assert not workers, f"workers {workers} outlived the killed coordinator"
    assert 4 <= len(before) < N_CASES
    assert [r["outcome"] for r in db_runs(out)] == ["running"]  # it never got to record its end
    assert_same_rows(before, ref_rows, before)

    summary = run_study(plan, out=out, workers=2, quiet=True)
    assert summary.skipped == len(before) and summary.stored == N_CASES - len(before)
    assert summary.exit_status == 0
    after = db_rows(out)
    assert set(after) == set(ref_rows)
    assert_same_rows(after, ref_rows)
    for i in before:
        assert after[i]["run_id"] == 1 and after[i]["attempts"] == 1 and after[i]["result"] == before[i]["result"]


def test_ctrl_c_stops_cleanly_and_resumes(study_file, reference, tmp_path, capsys):
    _, _, ref_rows, _ = reference
    out = tmp_path / "interrupted"
    proc = start_driver(["batch", str(study_file), "--out", str(out), "--workers", "2", "--chunk-size", "2"])
    try:
        wait_for_rows(out, 4, proc)
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole foreground group
        proc.wait(timeout=60)
    finally:
        with contextlib.suppress(ProcessLookupError):  # nothing of the run may stay behind
            os.killpg(proc.pid, signal.SIGKILL)
        _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    kept = db_rows(out)
    assert 4 <= len(kept) < N_CASES
    assert [r["outcome"] for r in db_runs(out)] == ["interrupted"]
    assert not list(out.glob("sweep_*.png"))  # no figures of a partial study
    assert_same_rows(kept, ref_rows, kept)

    assert cli.main(["batch", str(study_file), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    rows = db_rows(out)
    assert set(rows) == set(ref_rows)
    assert_same_rows(rows, ref_rows)


def test_injected_failure_is_recorded_and_retried(study_file, reference, tmp_path, monkeypatch, capsys):
    plan, _, ref_rows, _ = reference
    batch_faults.install(monkeypatch, fail={"index": {5}})
    summary = run_study(plan, out=tmp_path, workers=2, quiet=True)
    assert (summary.stored, summary.failed, summary.failed_total, summary.exit_status) == (N_CASES, 1, 1, 1)
    rows = db_rows(tmp_path)
    bad = plan.cases[5].id
    assert rows[bad]["status"] == FAILED and rows[bad]["min_eigenvalue"] is None and rows[bad]["result"] is None
    assert "RuntimeError: injected failure" in rows[bad]["error"] and "Traceback" in rows[bad]["error"]
    assert_same_rows(rows, ref_rows, set(ref_rows) - {bad})

    monkeypatch.undo()
    summary = run_study(plan, out=tmp_path, workers=2, quiet=True)
    assert (summary.skipped, summary.stored, summary.exit_status) == (N_CASES, 0, 1)  # failed cases stay failed
    capsys.readouterr()
    status = cli.main(["batch", str(study_file), "--out", str(tmp_path), "--workers", "2", "--retry-failed"])
    assert status == 0
    text = capsys.readouterr().out
    assert "23 already stored, 1 run now (1 succeeded" in text
    rows = db_rows(tmp_path)
    assert rows[bad]["attempts"] == 2 and rows[bad]["error"] is None
    assert_same_rows(rows, ref_rows)


def test_a_dying_worker_fails_only_its_case(reference, tmp_path, monkeypatch):
    plan, _, ref_rows, _ = reference
    victim = plan.cases[9]
    batch_faults.install(monkeypatch, crash={"id": victim.id[:8]})
    summary = run_study(plan, out=tmp_path, workers=2, chunk_size=4, quiet=True)
    assert (summary.stored, summary.failed, summary.exit_status) == (N_CASES, 1, 1)
    rows = db_rows(tmp_path)
    assert rows[victim.id]["status"] == FAILED
    assert "worker process died" in rows[victim.id]["error"]
    assert_same_rows(rows, ref_rows, set(ref_rows) - {victim.id})


def test_the_lock_refuses_a_second_run(study_file, reference, tmp_path, capsys):
    plan = reference[0]
    with StudyLock(tmp_path):
        with pytest.raises(StudyBusyError, match="another graspopt batch run is using"):
            run_study(plan, out=tmp_path, workers=1, quiet=True)
        assert cli.main(["batch", str(study_file), "--out", str(tmp_path), "--quiet"]) == 2
        assert "another graspopt batch run" in capsys.readouterr().err
    assert not (tmp_path / DATABASE_NAME).exists()


def test_a_database_of_another_problem_is_not_resumed(reference, tmp_path):
    plan, _, _, ref_dir = reference
    shutil.copy(ref_dir / DATABASE_NAME, tmp_path / DATABASE_NAME)
    other = plan_study(plan.problem, study={**plan.study.spec, "multistart": 3})
    with pytest.raises(StoreMismatchError, match="different problem or multistart"):
        run_study(other, out=tmp_path, workers=1, quiet=True)


def test_a_rejected_combination_is_stored_as_invalid():
    import tomllib

    raw = tomllib.loads(PROBLEM)
    # each value alone is valid (the others as in the file); init 3.2 below min 3.5 is not
    plan = plan_study(raw, study={"parameters": [{"path": "fingers[1].location.init", "values": [3.7, 3.2]},
                                                 {"path": "fingers[1].location.min", "values": [3.0, 3.5]}]})
    bad = next(c for c in plan.cases if c.params["fingers[1].location.init"] == 3.2
               and c.params["fingers[1].location.min"] == 3.5)
    [row] = run_chunk({"problem": plan.problem, "multistart": 1}, [bad.to_dict()])
    assert row["status"] == INVALID and row["success"] == 0
    assert "fingers[1].location.init: init location = 3.2 is outside [min, max] = [3.5, 4.4]" in row["error"]
    assert "result" not in row


# ----------------------------------------------------------------------------------------------------- export

def test_export_csv_has_one_row_per_case(reference, tmp_path, capsys):
    plan, _, rows, out = reference
    target = export_csv(out, tmp_path / "cases.csv")
    with open(target, newline="", encoding="utf-8") as handle:
        records = list(csv.DictReader(handle))
    assert len(records) == N_CASES
    assert [r["id"] for r in records] == [c.id for c in plan.cases]
    assert list(records[0])[:4] == ["id", "finger_defaults.friction", "object.semi_axes[1]", "mode"]
    # varied values as the user would write them (issue 14): linspace(0.2, 1.0, 4) to 15 significant digits
    assert {r["finger_defaults.friction"] for r in records} == {"0.2", "0.466666666666667", "0.733333333333333",
                                                                "1.0"}
    assert {r["object.semi_axes[1]"] for r in records} == {"0.025", "0.03", "0.035"}
    for record in records:
        row = rows[record["id"]]
        params = json.loads(row["params"])
        assert float(record["finger_defaults.friction"]) == pytest.approx(params["finger_defaults.friction"],
                                                                          rel=5e-15, abs=0)
        assert float(record["object.semi_axes[1]"]) == params["object.semi_axes[1]"]
        assert float(record["min_eigenvalue"]) == row["min_eigenvalue"]  # repr: exact round trip
        assert record["status"] == row["status"] and record["mode"] == row["mode"]
        assert float(record["solve_time"]) == row["solve_time"] and record["worker"] == row["worker"]

    assert cli.main(["export", str(out / DATABASE_NAME), "--out", str(tmp_path / "b.csv"), "--quiet"]) == 0
    assert (tmp_path / "b.csv").read_text(encoding="utf-8") == target.read_text(encoding="utf-8")
    assert cli.main(["export", str(tmp_path / "nowhere")]) == 2
    assert "no results database" in capsys.readouterr().err


# ----------------------------------------------------------------------------------------------------- the CLI

def test_cli_rejects_a_bad_study_with_exit_2(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(PROBLEM + '[study]\n[[study.parameters]]\npath = "fingers[5].friction"\nvalues = [0.1]\n',
                    encoding="utf-8")
    assert cli.main(["batch", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "study.parameters[0].path: 'fingers[5].friction': fingers has 3 entries" in err
    assert not (tmp_path / "out").exists()


def test_cli_dry_run_counts_without_running(study_file, reference, capsys):
    _, _, _, out = reference
    assert cli.main(["batch", str(study_file), "--out", str(out), "--dry-run"]) == 0
    text = capsys.readouterr().out
    assert f"{N_CASES} cases" in text and f"{N_CASES} stored" in text
    assert cli.main(["batch", str(study_file), "--out", str(out), "--dry-run", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["cases"]) == N_CASES and data["stored"] == N_CASES


# ----------------------------------------------------------------------------------------------------- pieces

class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_plain_lines_and_bar():
    rows = [{"status": "optimal", "success": 1}, {"status": "infeasible", "success": 0},
            {"status": FAILED, "success": 0}]
    stream = io.StringIO()
    progress = Progress("s", 3, quiet=False, stream=stream)
    progress.update(rows)
    line = stream.getvalue()
    assert line.startswith("[s] 3/3 cases (100 %), ok 1, unsuccessful 1, failed 1;") and "cases/s" in line
    quiet = io.StringIO()
    Progress("s", 3, quiet=True, stream=quiet).update(rows)
    assert quiet.getvalue() == ""
    terminal = _Terminal()
    bar = Progress("s", 3, quiet=False, stream=terminal)
    bar.update(rows)
    bar.close()
    assert "3/3" in terminal.getvalue() and "failed 1" in terminal.getvalue()


def test_sweep_series_by_hand():
    import tomllib

    plan = plan_study(tomllib.loads(PROBLEM), study={
        "modes": ["as_given"], "parameters": [{"path": "load.force[1]", "values": [-1.0, -2.0]},
                                              {"path": "finger_defaults.friction", "values": [0.3, 0.6]}]})
    values = {(-1.0, 0.3): (10.0, 8.0, 10.0), (-1.0, 0.6): (12.0, 11.0, 12.0), (-2.0, 0.3): (5.0, 1.0, 5.0)}
    rows = []
    for c in plan.cases:
        key = (c.params["load.force[1]"], c.params["finger_defaults.friction"])
        if key in values:
            best, lo, hi = values[key]
            rows.append({"id": c.id, "mode": c.mode, "params": c.params, "success": 1, "min_eigenvalue": best,
                         "starts_min": lo, "starts_max": hi})
        else:  # (-2, 0.6) failed
            rows.append({"id": c.id, "mode": c.mode, "params": c.params, "success": 0, "min_eigenvalue": None,
                         "starts_min": None, "starts_max": None})
    series = sweep_series(plan, rows)
    xs, best, lo, hi = series["load.force[1]"]["as_given"]
    assert xs == [-2.0, -1.0] and best == [5.0, 12.0] and lo == [1.0, 8.0] and hi == [5.0, 12.0]
    xs, best, lo, hi = series["finger_defaults.friction"]["as_given"]
    assert xs == [0.3, 0.6] and best == [10.0, 12.0] and lo == [1.0, 11.0] and hi == [10.0, 12.0]
    rows = [dict(r, success=0) for r in rows]
    assert all(math.isnan(b) for b in sweep_series(plan, rows)["load.force[1]"]["as_given"][1])


def test_workers_that_cannot_start_stop_the_run_with_a_message(reference, tmp_path, monkeypatch):
    monkeypatch.setattr(study_worker, "worker_init", os._exit)  # every worker process dies as it starts
    with pytest.raises(BatchError, match="the worker processes could not start") as info:
        run_study(reference[0], out=tmp_path, workers=2, quiet=True)
    assert info.value.exit_status == 1
    assert db_rows(tmp_path) == {}  # no case was blamed for it
    assert [r["outcome"] for r in db_runs(tmp_path)] == []


# ------------------------------------------------------------------------------------------ errors are never swallowed

def test_an_error_inside_the_solver_is_failed_not_invalid(reference, monkeypatch):
    """Only the reader's refusal of the case's own input is "invalid"; a GraspInputError raised by the solver (a
    bug, not the case's input) is "failed" with its traceback, so --retry-failed runs it again."""
    from graspopt.model import GraspInputError

    plan = reference[0]

    def broken_solver(problem, multistart):
        raise GraspInputError("stiffness", -1.0, "must be positive (raised inside the solver)")

    monkeypatch.setattr(study_worker, "begin_case_problem", broken_solver)  # the chunk's solve entry
    [row] = run_chunk({"problem": plan.problem, "multistart": 1}, [plan.cases[0].to_dict()])
    assert row["status"] == FAILED == "failed" and row["success"] == 0
    assert "Traceback" in row["error"] and "GraspInputError" in row["error"]
    assert "broken_solver" in row["error"]  # the traceback reaches into the raising frame
    assert "result" not in row and "stable" not in row


# ----------------------------------------------------------------------------------------------------- stored values

def _expected_design_paths(mode: str) -> list[str]:
    """By hand from PROBLEM: every finger has a free location, stiffness (2) and force (2); f_y of a sliding finger
    is held at 0 (finger 0 slides in "as_given", every finger in "sliding"); stiffness_angle is fixed."""
    paths = []
    for k in range(3):
        sliding = mode == "sliding" or k == 0
        paths += [f"fingers[{k}].location", f"fingers[{k}].stiffness[0]", f"fingers[{k}].stiffness[1]",
                  f"fingers[{k}].force[0]"] + ([] if sliding else [f"fingers[{k}].force[1]"])
    return paths


def test_rows_carry_stable_eigenvalues_and_design_variables(reference):
    import numpy as np

    from graspopt.result import SolveResult

    plan, _, raw_rows, out = reference
    with ResultStore(out / DATABASE_NAME, readonly=True) as store:
        rows = {r["id"]: r for r in store.rows()}
    assert set(rows) == set(raw_rows)
    for case in plan.cases:
        row = rows[case.id]
        result = SolveResult.from_dict(json.loads(raw_rows[case.id]["result"]))
        assert row["stable"] == raw_rows[case.id]["stable"] == int(result.stable)
        # eigenvalues against numpy's eigvalsh of the stored scaled stiffness matrix
        assert np.allclose(row["eigenvalues"], np.linalg.eigvalsh(np.asarray(result.scaled_H)), rtol=1e-10,
                           atol=0)
        assert row["min_eigenvalue"] == min(row["eigenvalues"])
        assert list(row["design"]) == _expected_design_paths(case.mode)
        for k, contact in enumerate(result.contacts):
            design = row["design"]
            assert design[f"fingers[{k}].location"] == result.locations[k]
            assert design[f"fingers[{k}].stiffness[0]"] == contact.stiffness[0]
            assert design[f"fingers[{k}].stiffness[1]"] == contact.stiffness[1]
            assert design[f"fingers[{k}].force[0]"] == contact.force[0]
            if f"fingers[{k}].force[1]" in design:
                assert design[f"fingers[{k}].force[1]"] == contact.force[1]
        # the solved design lies within the file's bounds (read from the case's own problem, not the result)
        problem = plan.problem_for(case)
        for path, value in row["design"].items():
            k, name = int(path[8]), path.split(".")[1]
            var = getattr(problem.fingers[k], name.split("[")[0])
            i = int(name.split("[")[1][0]) if "[" in name else 0
            assert var.lower[i] - 1e-9 <= value <= var.upper[i] + 1e-9, (path, value)
    assert all(r["stable"] == 1 for r in rows.values())  # every case of this study solves to a stable grasp


def test_a_free_stiffness_angle_is_a_design_variable():
    import tomllib

    from graspopt.result import SolveResult

    raw = tomllib.loads(PROBLEM)
    raw["fingers"][2]["stiffness_angle"] = {"init": 3.0, "min": 2.5, "max": 3.5}
    plan = plan_study(raw, study={"parameters": [{"path": "load.force[1]", "values": [-2.0]}]})
    [row] = run_chunk({"problem": plan.problem, "multistart": 1}, [plan.cases[0].to_dict()])
    design = json.loads(row["design"])
    result = SolveResult.from_dict(json.loads(row["result"]))
    assert design["fingers[2].stiffness_angle"] == result.contacts[2].stiffness_angle
    assert 2.5 - 1e-9 <= design["fingers[2].stiffness_angle"] <= 3.5 + 1e-9
    assert "fingers[0].stiffness_angle" not in design and "fingers[1].stiffness_angle" not in design


def test_export_has_design_eigenvalue_and_stable_columns(reference, tmp_path):
    plan, _, rows, out = reference
    target = export_csv(out, tmp_path / "cases.csv")
    with open(target, newline="", encoding="utf-8") as handle:
        reader = csv.reader(handle)
        header = next(reader)
        records = [dict(zip(header, r, strict=True)) for r in reader]
    design = [h for h in header if h.startswith("fingers[")]
    # union over the modes, first seen first: "as_given" cases come first in the plan
    assert design == [p for p in _expected_design_paths("as_given")]
    assert header[3:11] == ["mode", "status", "success", "stable", "min_eigenvalue", "eigenvalues[0]",
                            "eigenvalues[1]", "eigenvalues[2]"]
    for record in records:
        row = rows[record["id"]]
        stored = json.loads(row["design"])
        for path in design:
            assert record[path] == ("" if path not in stored else repr(stored[path]))
            if path in stored:
                assert float(record[path]) == stored[path]  # exact
        assert [float(record[f"eigenvalues[{i}]"]) for i in range(3)] == json.loads(row["eigenvalues"])
        assert record["stable"] == str(row["stable"]) == "1" and record["success"] == "1"


def test_docs_sql_example_selects_success_and_stable(reference):
    """The SQL of docs/batch.md runs on a real store, and averages only successful, stable cases."""
    import re

    _, _, rows, out = reference
    text = (Path(__file__).parents[1] / "docs" / "batch.md").read_text(encoding="utf-8")
    queries = re.findall(r'sqlite3 \S+ "(select [^"]+)"', text.replace("\n", " "))
    assert queries and all("success and stable" in q.lower() for q in queries)
    conn = sqlite3.connect(out / DATABASE_NAME)
    try:
        got = dict(conn.execute(queries[0]).fetchall())
    finally:
        conn.close()
    for mode in ("as_given", "sliding"):
        values = [r["min_eigenvalue"] for r in rows.values() if r["mode"] == mode and r["success"] and r["stable"]]
        assert got[mode] == pytest.approx(sum(values) / len(values), rel=1e-12)


# ----------------------------------------------------------------------------------------------------- user_float

def test_user_float_examples_and_distinct_values():
    from graspopt.batch import export_rows, user_float

    assert user_float(0.30000000000000004) == "0.3"
    assert user_float(0.1 + 0.2) == "0.3" and user_float(1.0) == "1.0" and user_float(-2.5e-7) == "-2.5e-07"
    assert user_float(1 / 3) == "0.333333333333333"
    # two study values that 15 digits would merge keep their exact repr (each written value names one value)
    a, b = 0.1, 0.1 + 2.0 ** -56
    meta = {"study": {"parameters": [{"path": "x", "label": "x"}]}}
    rows = [{"id": str(i), "params": {"x": v}, "mode": "as_given", "status": "optimal"} for i, v in enumerate((a, b))]
    header, records = export_rows(meta, rows)
    assert [r[1] for r in records] == [repr(a), repr(b)] and repr(a) != repr(b)


@pytest.mark.parametrize("digits", [1, 5, 15])
def test_user_float_round_trips_short_decimals(digits):
    from hypothesis import given
    from hypothesis import strategies as st

    from graspopt.batch import user_float

    @given(st.integers(-10 ** digits + 1, 10 ** digits - 1), st.integers(-30, 30), st.floats(allow_nan=False,
                                                                                            allow_infinity=False))
    def check(mantissa, exponent, anything):
        text = f"{mantissa}e{exponent}"
        assert user_float(float(text)) == repr(float(text))  # a short decimal is written as itself
        written = float(user_float(anything))
        assert abs(written - anything) <= 1e-14 * abs(anything)  # never further than the 15th digit

    check()


# ----------------------------------------------------------------------------------------------------- damaged stores

def _damage(database: Path, how: str) -> None:
    data = database.read_bytes()
    page = 4096
    if how == "garbage_header":
        database.write_bytes(b"this is not SQLite at all\n" * 200)
    elif how == "garbage_inside":  # whole pages of the file (from the third on) overwritten
        assert len(data) > 6 * page
        noise = bytes((i * 7919 + 13) % 251 for i in range(3 * page))
        database.write_bytes(data[:2 * page] + noise + data[5 * page:])
    elif how == "truncated":
        database.write_bytes(data[:len(data) // 2])
    elif how == "empty":
        database.write_bytes(b"")
    elif how == "other_sqlite":
        database.unlink()
        conn = sqlite3.connect(database)
        conn.execute("CREATE TABLE notes (x TEXT)")
        conn.commit()
        conn.close()


@pytest.mark.parametrize("how", ["garbage_header", "garbage_inside", "truncated", "empty", "other_sqlite"])
def test_a_damaged_database_is_refused_naming_the_file(how, study_file, reference, tmp_path, capsys):
    from graspopt.batch import CorruptStoreError

    plan, _, _, ref_dir = reference
    shutil.copy(ref_dir / DATABASE_NAME, tmp_path / DATABASE_NAME)
    database = tmp_path / DATABASE_NAME
    _damage(database, how)
    before = database.read_bytes()
    with pytest.raises(CorruptStoreError, match="--fresh") as info:
        run_study(plan, out=tmp_path, workers=1, quiet=True)
    assert str(database) in str(info.value) and info.value.exit_status == 2
    for argv in (["batch", str(study_file), "--out", str(tmp_path), "--quiet"],
                 ["batch", str(study_file), "--out", str(tmp_path), "--dry-run"],
                 ["export", str(tmp_path), "--out", str(tmp_path / "x.csv")]):
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert str(database) in err and "move it aside" in err.lower() and "--fresh" in err, err
        assert "internal error" not in err and "Traceback" not in err
    assert database.read_bytes() == before  # nothing re-run over it, nothing written into it
    assert not (tmp_path / "x.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([DATABASE_NAME, "study.lock"])


def test_fresh_moves_a_damaged_database_aside_and_starts_again(study_file, reference, tmp_path, capsys):
    _, _, ref_rows, ref_dir = reference
    database = tmp_path / DATABASE_NAME
    shutil.copy(ref_dir / DATABASE_NAME, database)
    _damage(database, "truncated")
    damaged = database.read_bytes()
    assert cli.main(["batch", str(study_file), "--out", str(tmp_path), "--workers", "2", "--fresh",
                     "--no-plots"]) == 0
    err = capsys.readouterr().err
    [kept] = tmp_path.glob(f"{DATABASE_NAME}.broken-*")
    assert kept.read_bytes() == damaged and str(kept) in err
    rows = db_rows(tmp_path)
    assert set(rows) == set(ref_rows)
    assert_same_rows(rows, ref_rows)


# ----------------------------------------------------------------------------------------------------- export --out

def test_export_out_replaces_only_a_regular_file(reference, tmp_path, capsys):
    _, _, _, out = reference
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    folder = tmp_path / "folder.csv"
    folder.mkdir()
    kept = tmp_path / "kept.csv"
    kept.write_text("precious\n", encoding="utf-8")
    link = tmp_path / "link.csv"
    link.symlink_to(kept)
    dangling = tmp_path / "dangling.csv"
    dangling.symlink_to(tmp_path / "nowhere.csv")
    cases = {fifo: "a FIFO", folder: "a directory", link: "symbolic link", dangling: "symbolic link",
             Path("/dev/null"): "a device", tmp_path / "no" / "such.csv": "does not exist"}
    for target, what in cases.items():
        assert cli.main(["export", str(out), "--out", str(target)]) == 2, target
        err = capsys.readouterr().err
        assert str(target) in err and what in err and "Traceback" not in err, err
    assert kept.read_text(encoding="utf-8") == "precious\n" and link.is_symlink() and fifo.is_fifo()
    assert not (tmp_path / "nowhere.csv").exists() and list(folder.iterdir()) == []

    regular = tmp_path / "old.csv"
    regular.write_text("old\n", encoding="utf-8")
    inode = regular.stat().st_ino
    assert cli.main(["export", str(out), "--out", str(regular), "--quiet"]) == 0
    assert regular.read_text(encoding="utf-8").startswith("id,")
    assert regular.stat().st_ino != inode  # a new file renamed over the old one (atomic), not rewritten in place
    assert not list(tmp_path.glob(".*.tmp"))


# ----------------------------------------------------------------------------------------------------- figures

def test_cli_draws_the_sweep_figures_from_the_stored_rows(study_file, reference, tmp_path, monkeypatch):
    """A grid over two parameters: the CLI asks graspopt.plot.plot_sweep_grid for a heat map (no band that would
    span the other parameter); its cells are the stored values (plain sqlite3 rows, one case per cell and mode)."""
    import numpy as np

    import graspopt.plot as plot

    _, _, ref_rows, ref_dir = reference
    shutil.copy(ref_dir / DATABASE_NAME, tmp_path / DATABASE_NAME)
    drawn = []
    real = plot.plot_sweep_grid

    def spy(*args, **kwargs):
        drawn.append((kwargs["kind"], real(*args, **kwargs)))
        return drawn[-1][1]

    monkeypatch.setattr(plot, "plot_sweep_grid", spy)
    assert cli.main(["batch", str(study_file), "--out", str(tmp_path), "--quiet"]) == 0  # all stored: no solve
    names = sorted(p.name for p in tmp_path.glob("sweep_*.png"))
    stem = "finger_defaults.friction_object.semi_axes_1"
    assert names == [f"sweep_grid_{stem}.png", f"sweep_lines_{stem}.png"]
    for name in names:
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [k for k, _ in drawn] == ["heatmap", "lines"]
    heat = drawn[0][1]
    xs = sorted({json.loads(r["params"])["finger_defaults.friction"] for r in ref_rows.values()})
    ys = [0.025, 0.03, 0.035]
    for mode in ("as_given", "sliding"):
        [mesh] = [c for ax in heat.axes for c in ax.collections if c.get_gid() == f"sweep-grid-{mode}"]
        expected = np.full((len(ys), len(xs)), np.nan)
        for r in ref_rows.values():
            if r["mode"] == mode:
                p = json.loads(r["params"])
                expected[ys.index(p["object.semi_axes[1]"]), xs.index(p["finger_defaults.friction"])] = \
                    r["min_eigenvalue"]
        assert np.array_equal(np.asarray(mesh.get_array()).reshape(expected.shape), expected)


def test_a_version_1_database_gets_the_new_columns(reference, tmp_path):
    """A store written before the stable/eigenvalues/design columns resumes: the columns are added (NULL for the
    old rows) and the new cases fill them."""
    plan, _, ref_rows, ref_dir = reference
    database = tmp_path / DATABASE_NAME
    shutil.copy(ref_dir / DATABASE_NAME, database)
    conn = sqlite3.connect(database)
    for column in ("stable", "eigenvalues", "design"):
        conn.execute(f"ALTER TABLE cases DROP COLUMN {column}")
    old = plan.cases[:3]
    conn.execute(f"DELETE FROM cases WHERE id NOT IN ({', '.join('?' for _ in old)})", [c.id for c in old])
    conn.commit()
    conn.close()
    summary = run_study(plan, out=tmp_path, workers=2, quiet=True)
    assert (summary.skipped, summary.stored, summary.exit_status) == (3, N_CASES - 3, 0)
    rows = db_rows(tmp_path)
    assert_same_rows(rows, ref_rows)
    for case in plan.cases:
        row = rows[case.id]
        if case in old:
            assert row["stable"] is None and row["design"] is None and row["eigenvalues"] is None
        else:
            assert row["stable"] == ref_rows[case.id]["stable"] and row["design"] == ref_rows[case.id]["design"]
    with ResultStore(database, readonly=True) as store:
        assert store.meta()["schema_version"] == 3


def test_study_modules_import_only_downwards():
    """The study layer's modules (read with ast, imports anywhere in the module, also inside functions) never import
    the CLI or the figures, and import each other in one order only (no cycles)."""
    import ast

    order = ["study_store", "study_worker", "study_progress", "study_backends", "study_runner", "study_export",
             "batch"]
    root = Path(__file__).parents[1] / "graspopt"
    for position, name in enumerate(order):
        tree = ast.parse((root / f"{name}.py").read_text(encoding="utf-8"))
        imported = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                imported |= {node.module} if node.module else {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("graspopt"):
                imported.add(node.module.removeprefix("graspopt").lstrip("."))
        imported = {m.split(".")[0] for m in imported}
        assert not imported & {"cli", "cli_study", "plot", "shape_plots", "__main__"}, (name, imported)
        assert not imported & set(order[position:]), (name, imported & set(order[position:]))


def test_fuzzed_databases_are_exported_or_refused_never_an_internal_error(reference, tmp_path, capsys):
    """A seeded generator of damaged copies of a real store (bytes flipped anywhere, runs of zeros, truncation at
    any length): `export` either works (the damage hit a value: exit 0) or refuses with exit 2 naming the file."""
    import random

    _, _, _, ref_dir = reference
    data = (ref_dir / DATABASE_NAME).read_bytes()
    rng = random.Random(20261215)
    outcomes = {0: 0, 2: 0}
    for trial in range(60):
        damaged = bytearray(data)
        kind = trial % 3
        if kind == 0:
            for _ in range(rng.randint(1, 64)):
                damaged[rng.randrange(len(damaged))] = rng.randrange(256)
        elif kind == 1:
            start = rng.randrange(len(damaged))
            end = min(len(damaged), start + rng.randint(1, 4096))
            damaged[start:end] = bytes(end - start)  # a run of zeros
        else:
            damaged = damaged[:rng.randrange(len(damaged))]
        folder = tmp_path / f"t{trial}"
        folder.mkdir()
        (folder / DATABASE_NAME).write_bytes(bytes(damaged))
        status = cli.main(["export", str(folder), "--out", str(folder / "out.csv"), "--quiet"])
        err = capsys.readouterr().err
        assert status in (0, 2), (trial, err)
        assert "internal error" not in err and "Traceback" not in err, (trial, err)
        if status == 2:
            assert str(folder / DATABASE_NAME) in err and not (folder / "out.csv").exists()
        outcomes[status] += 1
    assert outcomes[2] >= 20, outcomes  # most damage is found
