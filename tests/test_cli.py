"""The command line (graspopt.cli, ``python -m graspopt``) and the results folder (graspopt.results_io).

Bad input goes through the real command in a subprocess: exit status 2, the key path in the message, no traceback,
nothing written. Every test writes into tmp_path (``--out``), never into the repository's results/.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from graspopt import cli
from graspopt.mechanics import grasp_gradient_hessian
from graspopt.problem import characteristic_length
from graspopt.problem_file import load_problem, load_problem_file
from graspopt.results_io import (
    atomic_open,
    json_ready,
    read_json,
    results_dir,
    save_figure_atomic,
    write_json_atomic,
    write_text_atomic,
)

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"

GOOD = """
name = "cli-two-fingers"
description = "two fingers on a disc, stiffness free"
[object]
shape = "circle"
radius = 0.04
[finger_defaults]
tip_radius = 0.01
stiffness = { init = [500, 500], min = [100, 100], max = [1500, 1500] }
force = { init = [-3, 0], min = [-10, -3], max = [-0.5, 3] }
[[fingers]]
location = 0.0
[[fingers]]
location = 3.141592653589793
[constraints]
stiffness_budget = 4000.0
[solver]
multistart = 2
"""


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONWARNINGS": "error"}
    return subprocess.run([sys.executable, "-m", "graspopt", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd or ROOT, env=env, timeout=300)


def assert_clean(proc: subprocess.CompletedProcess) -> None:
    assert "Traceback" not in proc.stdout + proc.stderr, proc.stderr


def write(tmp_path: Path, text: str, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def snapshot(directory: Path) -> dict[str, tuple[bytes, int]]:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(directory.iterdir())}


# ------------------------------------------------------------------------------------- bad input, real command

# (file text, key path that the message must name, a fragment of what was expected)
BAD_FILES = {
    "unknown key": (GOOD.replace("radius = 0.04", "radius = 0.04\nradious = 1"), "object.radious",
                    "did you mean 'radius'"),
    "wrong type": (GOOD.replace("location = 0.0", 'location = "east"'), "fingers[0].location",
                   "expected a number"),
    "out of range": (GOOD.replace("multistart = 2", "multistart = -3"), "solver.multistart", ">= 1"),
    "location without a shape": (GOOD.replace('shape = "circle"\nradius = 0.04', ""), "fingers[0].location",
                                 "needs an object shape"),
    "sliding finger with a tangential force": (
        GOOD.replace("location = 0.0", 'location = 0.0\nmode = "sliding"\nforce = [-2.0, 0.5]'), "fingers[0].force",
        "tangential force"),
    "min > max": (GOOD.replace("max = [1500, 1500]", "max = [1500, 50]"), "finger_defaults.stiffness.min",
                  "above max s_y"),
    "init outside [min, max]": (GOOD.replace("init = [-3, 0]", "init = [-30, 0]"), "finger_defaults.force.init",
                                "outside"),
    "budget below the fixed values": (GOOD.replace("stiffness_budget = 4000.0", "stiffness_budget = 300.0"),
                                      "constraints.stiffness_budget", "below"),
    "shape error from the dataclass": (GOOD.replace("radius = 0.04", "radius = -0.04"), "object.radius", "> 0"),
    "concave contact, tip too flat": (GOOD.replace("tip_radius = 0.01", "tip_curvature = -30.0"),
                                      "fingers[0].tip_curvature", "kappa_o + kappa_f"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_check_rejects_bad_files_with_status_2(tmp_path, case):
    text, key, fragment = BAD_FILES[case]
    proc = run("check", write(tmp_path, text))
    assert proc.returncode == 2, proc.stderr
    assert_clean(proc)
    assert "bad.toml" in proc.stderr and f"{key}: " in proc.stderr and fragment in proc.stderr, proc.stderr


def test_not_toml_reports_line_and_column(tmp_path):
    proc = run("check", write(tmp_path, GOOD.replace("[constraints]", "[constraints")))
    assert proc.returncode == 2 and "not valid TOML" in proc.stderr
    line = GOOD.splitlines().index("[constraints]") + 1
    assert f"bad.toml: line {line}, column" in proc.stderr
    assert_clean(proc)


def test_every_problem_is_reported_at_once_and_as_json(tmp_path):
    text = (GOOD.replace("radius = 0.04", "radius = 0.04\ncolour = 'red'").replace("location = 0.0", "location = []")
            .replace("seed", "seed").replace("multistart = 2", "multistart = 2\nseed = 'x'"))
    path = write(tmp_path, text)
    proc = run("check", path)
    assert proc.returncode == 2 and "3 problems" in proc.stderr
    for key in ("object.colour", "fingers[0].location", "solver.seed"):
        assert key in proc.stderr
    assert_clean(proc)
    proc = run("check", path, "--json")
    assert proc.returncode == 2
    report = json.loads(proc.stdout)
    assert report["ok"] is False and {e["key"] for e in report["errors"]} == {"object.colour", "fingers[0].location",
                                                                               "solver.seed"}


def test_missing_file_and_bad_arguments(tmp_path):
    proc = run("check", tmp_path / "nope.toml")
    assert proc.returncode == 2 and "file not found" in proc.stderr
    assert_clean(proc)
    for args in ([], ["frobnicate"], ["solve"], ["solve", "x.toml", "--multistart", "0"],
                 ["solve", "x.toml", "--set", "no-equals-sign"]):
        proc = run(*args)
        assert proc.returncode == 2, (args, proc.stderr)
        assert_clean(proc)


def test_a_rejected_file_leaves_an_existing_results_folder_untouched(tmp_path):
    out = tmp_path / "results" / "cli-two-fingers"
    out.mkdir(parents=True)
    (out / "result.json").write_text('{"old": true}\n')
    (out / "report.md").write_text("# old report\n")
    before = snapshot(out)
    bad = write(tmp_path, GOOD.replace("location = 3.141592653589793", "location = 'west'"))
    for command in ("solve", "analyze", "check"):
        proc = run(command, bad, "--out", out)
        assert proc.returncode == 2 and "fingers[1].location" in proc.stderr
        assert_clean(proc)
    # and with the default folder (results/<name> in the working directory): not even created
    proc = run("solve", bad, cwd=tmp_path / "results")
    assert proc.returncode == 2
    assert snapshot(out) == before
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["cli-two-fingers"]


# ------------------------------------------------------------------------------------- commands that work

def test_check_summarizes_a_good_file(tmp_path):
    proc = run("check", write(tmp_path, GOOD, "good.toml"))
    assert proc.returncode == 0, proc.stderr
    assert "good.toml: OK" in proc.stdout and "N/m" in proc.stdout and "2 finger(s)" in proc.stdout
    proc = run("check", write(tmp_path, GOOD, "good.toml"), "--json", "--set", "solver.seed=5")
    summary = json.loads(proc.stdout)
    assert summary["ok"] and summary["name"] == "cli-two-fingers" and summary["solver"]["seed"] == 5
    assert summary["n_free"] == 2 * 4  # stiffness and force of each finger; fixed locations
    assert list(tmp_path.iterdir()) == [tmp_path / "good.toml"]  # check writes nothing


def test_help_everywhere_with_examples():
    proc = run("--help")
    assert proc.returncode == 0 and "examples:" in proc.stdout
    for name in cli.COMMANDS:
        proc = run(name, "--help")
        assert proc.returncode == 0, name
        assert "examples:" in proc.stdout and "--out" in proc.stdout and "--json" in proc.stdout, name


def test_console_script_is_installed():
    script = shutil.which("graspopt", path=str(Path(sys.executable).parent))
    if script is None:
        pytest.skip("the graspopt console script is not installed in this environment (pip install -e .)")
    proc = subprocess.run([script, "--version"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.startswith("graspopt ")


def test_solve_then_plot_round_trip(tmp_path):
    """file -> problem -> result.json -> problem.toml and figures -> plot again."""
    pytest.importorskip("graspopt.optimize")
    source = write(tmp_path, GOOD, "good.toml")
    out = tmp_path / "out"
    proc = run("solve", source, "--out", out, "--seed", "3")
    assert proc.returncode == 0, proc.stderr
    assert_clean(proc)
    assert "min eigenvalue" in proc.stdout and "N/m" in proc.stdout and str(out.name) in proc.stdout

    from graspopt.result import SolveResult

    data = read_json(out / "result.json")
    assert data["metadata"]["command"] == "solve" and data["metadata"]["seed"] == 3
    assert data["metadata"]["source"] == str(source) and data["metadata"]["versions"]["graspopt"]
    result = SolveResult.from_dict(data)
    assert result.success and result.status == "optimal"
    expected = load_problem(source)
    assert result.problem == expected.replace(solver=expected.solver.__class__(multistart=2, seed=3))
    # the numbers in the file are the grasp's: recompute G and the eigenvalues from the stored contacts
    G, H = grasp_gradient_hessian(result.contacts, result.problem.load)
    L = characteristic_length(result.problem)
    D = np.diag([1.0, 1.0, 1.0 / L])
    np.testing.assert_allclose(np.linalg.eigvalsh(D @ H @ D), result.eigenvalues, rtol=1e-10, atol=1e-9)
    assert np.max(np.abs(D @ G)) < 1e-6
    # two fingers on a disc, rolling, stiffness budget 4000 N/m with at most 1500 N/m per spring:
    # lambda_min <= (H11 + H22) / 2 = sum(s_x + s_y) / 2 <= 2000 N/m
    assert 0 < result.min_eigenvalue <= 2000.0 * (1 + 1e-8)

    # the problem as solved, re-readable
    again = load_problem_file(out / "problem.toml").problem
    assert again.replace(source=None) == result.problem.replace(source=None)
    # the report and the figures
    report = (out / "report.md").read_text()
    assert "cli-two-fingers" in report and "N/m" in report and "result.json" in report
    if (ROOT / "graspopt" / "plot.py").exists():
        for name in ("grasp.png", "modes.png"):
            assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert "![grasp](grasp.png)" in report
        figs = tmp_path / "figs"
        proc = run("plot", out / "result.json", "--out", figs, "--format", "svg")
        assert proc.returncode == 0, proc.stderr
        assert (figs / "grasp.svg").read_text().lstrip().startswith(("<?xml", "<svg"))
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary files left


def test_solve_json_summary(tmp_path):
    pytest.importorskip("graspopt.optimize")
    proc = run("solve", write(tmp_path, GOOD, "good.toml"), "--out", tmp_path / "o", "--json", "--no-plot")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)  # stdout is JSON only
    assert summary["ok"] and summary["status"] == "optimal" and summary["name"] == "cli-two-fingers"
    assert summary["min_eigenvalue"] > 0 and len(summary["eigenvalues"]) == 3
    assert {Path(f).name for f in summary["files"]} == {"result.json", "problem.toml", "design.toml", "report.md"}
    proc = run("solve", write(tmp_path, GOOD, "good.toml"), "--out", tmp_path / "q", "--quiet", "--no-plot")
    assert proc.returncode == 0 and proc.stdout == ""


def test_solve_checks_the_optimum_with_the_fixed_location_sdp(tmp_path):
    """By default ``solve`` says how sure it is: the fixed-location SDP at the returned locations (global over
    stiffnesses and forces) agrees with the optimum; ``--no-sdp-check`` skips it."""
    pytest.importorskip("cvxpy")
    problem = write(tmp_path, GOOD, "good.toml")
    proc = run("solve", problem, "--out", tmp_path / "o", "--json", "--no-plot")
    assert proc.returncode == 0, proc.stderr
    search = json.loads(proc.stdout)["search"]
    stored = read_json(tmp_path / "o" / "result.json")
    value = stored["min_eigenvalue"]
    assert search["sdp_agrees"] is True and stored["multistart"]["sdp_agrees"] is True
    assert abs(search["sdp_value"] - value) <= 1e-6 * abs(search["sdp_value"])
    assert search["reached_best"] >= 1 and search["starts"] >= search["reached_best"]
    assert "the fixed-location SDP there agrees" in (tmp_path / "o" / "report.md").read_text()
    proc = run("solve", problem, "--out", tmp_path / "n", "--json", "--no-plot", "--no-sdp-check")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["search"]["sdp_agrees"] is None
    assert "fixed-location SDP" not in (tmp_path / "n" / "report.md").read_text()


def test_analyze_writes_the_report(tmp_path):
    pytest.importorskip("graspopt.analysis")
    out = tmp_path / "a"
    proc = run("analyze", PROBLEMS / "block.toml", "--out", out, "--no-plot")
    assert proc.returncode == 0, proc.stderr
    assert_clean(proc)
    data = read_json(out / "analysis.json")
    assert data["analysis"]["stable"] is True and data["metadata"]["command"] == "analyze"
    # block (docs/conventions.md): H = diag(2 s_x, 2 s_y, 2 s_y w^2 + 2 f_n (r - w)), from the file's numbers
    s_x, s_y, w, f_n, r = 1000.0, 400.0, 0.03, 5.0, 0.01
    np.testing.assert_allclose(data["analysis"]["H"], np.diag([2 * s_x, 2 * s_y, 2 * s_y * w**2 + 2 * f_n * (r - w)]),
                               rtol=0, atol=1e-10)
    assert "Stability report" in (out / "analysis.md").read_text()


def test_compare_writes_the_comparison(tmp_path):
    pytest.importorskip("graspopt.compare")
    out = tmp_path / "c"
    proc = run("compare", write(tmp_path, GOOD, "good.toml"), "--out", out, "--no-plot", "--json")
    assert proc.returncode == 0, proc.stderr
    assert_clean(proc)
    summary = json.loads(proc.stdout)
    assert summary["ok"] and summary["command"] == "compare"
    data = read_json(out / "compare.json")
    assert data["metadata"]["command"] == "compare" and "compare" in data
    assert (out / "compare.md").read_text().startswith("# Comparison: cli-two-fingers")


def test_plot_rejects_what_is_not_a_result(tmp_path):
    bad_json = write(tmp_path, "{not json", "r.json")
    proc = run("plot", bad_json)
    assert proc.returncode == 2 and "not valid JSON (line 1" in proc.stderr
    assert_clean(proc)
    other = write(tmp_path, '{"a": 1}', "o.json")
    proc = run("plot", other)
    assert proc.returncode == 2 and "not a graspopt result" in proc.stderr
    proc = run("plot", tmp_path / "missing.json")
    assert proc.returncode == 2 and "file not found" in proc.stderr


# ------------------------------------------------------------------------------------- registry, unavailable parts

@pytest.fixture
def scratch_command():
    """Remove the test's own commands afterwards (only those: plugins may register theirs meanwhile)."""
    yield
    for name in ("frobnicate", "boom"):
        cli.COMMANDS.pop(name, None)


def test_register_command_and_a_clean_command_error(scratch_command, tmp_path, capsys):
    calls = []

    def configure(parser):
        parser.add_argument("file")

    def run_it(args):
        calls.append(args.file)
        raise cli.CommandError("the frobnicator cannot frobnicate x.toml")

    cli.register_command("frobnicate", help="test", run=run_it, configure=configure, examples="graspopt frobnicate x")
    with pytest.raises(ValueError, match="already registered"):
        cli.register_command("frobnicate", help="test", run=run_it)
    assert "frobnicate" in cli.build_parser().format_help()
    status = cli.main(["frobnicate", "x.toml", "--json"])
    out, err = capsys.readouterr()
    assert status == 1 and calls == ["x.toml"]
    assert "the frobnicator cannot frobnicate x.toml" in err and "Traceback" not in err
    assert json.loads(out) == {"ok": False, "command": "frobnicate",
                               "error": "the frobnicator cannot frobnicate x.toml"}


def test_internal_errors_are_reported_without_traceback(scratch_command, capsys):
    def boom(args):
        raise RuntimeError("kaput")

    cli.register_command("boom", help="test", run=boom, problem_options=False)
    assert cli.main(["boom"]) == 1
    err = capsys.readouterr().err
    assert "internal error in 'graspopt boom': RuntimeError: kaput" in err and "Traceback" not in err
    assert cli.main(["boom", "--debug"]) == 1
    assert "Traceback" in capsys.readouterr().err


def test_the_library_imports_no_cli_and_a_broken_study_module_is_an_error():
    """`import graspopt` loads no command-line code; the CLI imports its study commands directly, so a broken
    graspopt.cli_study is an import error of the CLI, never a warning with the commands missing."""
    code = ("import sys, graspopt, graspopt.batch; "
            "print(sorted(m for m in sys.modules if m.startswith('graspopt.cli')))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
    code = ("import graspopt.cli_study as study\n"
            "def broken(*args, **kwargs):\n    raise RuntimeError('the study commands are broken')\n"
            "study.register = broken\nimport graspopt.cli\nprint('imported')")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "RuntimeError: the study commands are broken" in proc.stderr
    assert "imported" not in proc.stdout
    assert {"batch", "export"} <= set(cli.COMMANDS)


# ------------------------------------------------------------------------------------- results_io

def test_results_dir():
    assert results_dir("flagship") == Path("results") / "flagship"
    assert results_dir(load_problem(PROBLEMS / "block.toml")) == Path("results") / "block"
    assert results_dir("x", out="/tmp/elsewhere") == Path("/tmp/elsewhere")
    for bad in ("", "a/b", "..", None):
        with pytest.raises(ValueError):
            results_dir(bad)


def test_atomic_text_and_json_writes(tmp_path):
    path = tmp_path / "sub" / "r.json"
    write_json_atomic(path, {"a": np.float64(1.5), "b": np.arange(3), "c": math.nan, "d": (math.inf, -math.inf),
                             "e": Path("x")})
    assert json.loads(path.read_text()) == {"a": 1.5, "b": [0, 1, 2], "c": None, "d": ["inf", "-inf"], "e": "x"}
    old = path.read_bytes()
    with pytest.raises(TypeError):
        write_json_atomic(path, {"bad": object()})
    assert path.read_bytes() == old
    with pytest.raises(RuntimeError), atomic_open(path) as handle:
        handle.write("partial")
        raise RuntimeError("crash while writing")
    assert path.read_bytes() == old
    assert sorted(p.name for p in path.parent.iterdir()) == ["r.json"]  # no temporary file left behind
    write_text_atomic(path, "new\n")
    assert path.read_text() == "new\n"
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_save_figure_atomic(tmp_path):
    from matplotlib.figure import Figure

    fig = Figure()
    fig.add_subplot().plot([0, 1], [0, 1])
    png = save_figure_atomic(fig, tmp_path / "f.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    old = png.read_bytes()

    class Broken:
        def savefig(self, handle, **kwargs):
            handle.write(b"half a figure")
            raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        save_figure_atomic(Broken(), png)
    assert png.read_bytes() == old and sorted(p.name for p in tmp_path.iterdir()) == ["f.png"]
    with pytest.raises(ValueError, match="suffix"):
        save_figure_atomic(fig, tmp_path / "nosuffix")


def test_json_ready_is_strict_json():
    data = json_ready({"x": [np.nan, np.int64(3), np.bool_(True)], 1: {"y": np.array([[1.0, 2.0]])}})
    assert data == {"x": [None, 3, True], "1": {"y": [[1.0, 2.0]]}}
    json.dumps(data, allow_nan=False)


def test_analyze_and_compare_write_their_figures(tmp_path):
    """The figures are written with the figure options, and what they show is read from the report drawn."""
    import re

    import matplotlib.image as mpimg

    from graspopt import analysis, plot

    out = tmp_path / "fig"
    assert cli.main(["analyze", str(PROBLEMS / "block.toml"), "--out", str(out), "--quiet", "--dpi", "80",
                     "--figsize", "4x3", "--units", "m"]) == 0
    for name in ("grasp", "modes", "sensitivities", "error_budget"):
        image = mpimg.imread(out / f"analysis_{name}.png")
        # 4 x 3 inches at 80 dpi, give or take the tight bounding box (0.1 inch padding, a title's overhang)
        assert 0.8 * 4 * 80 <= image.shape[1] <= 4.5 * 80 and 0.8 * 3 * 80 <= image.shape[0] <= 3.5 * 80, name
    problem = load_problem(PROBLEMS / "block.toml")
    report = analysis.analyze(problem)
    kit = cli._FigureKit(plot=plot, units="m")
    figures = {stem: draw() for stem, draw in cli._analysis_figures(kit, analysis, report, problem)}
    assert set(figures) == {"grasp", "modes", "sensitivities", "error_budget"}
    shown = [float(re.search(r"= (\S+) N/m", ax.get_title()).group(1)) for ax in figures["modes"].axes]
    np.testing.assert_allclose(shown, report.eigenvalues, rtol=5e-4)  # the report's eigenvalues, load included
    assert figures["grasp"].axes[0].get_xlabel() == "x (m)"
    assert cli.main(["compare", str(PROBLEMS / "block.toml"), "--out", str(out), "--quiet", "--multistart", "2",
                     "--format", "svg"]) == 0
    assert (out / "compare.json").exists()
    assert (out / "compare_designs.svg").read_text().lstrip().startswith(("<?xml", "<svg"))


# ------------------------------------------------------------------- hardening: check = solve/batch, --out, signals

def in_process(capsys, *args) -> tuple[int, str, str]:
    status = cli.main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err, err
    return status, out, err


def test_check_validates_the_study_as_batch_does(tmp_path, capsys):
    study = GOOD + '\n[study]\ncombin = "grid"\n[[study.parameters]]\npath = "constraints.stiffness_budget"\n' \
                   'values = [3000.0, 5000.0]\n'
    status, _, err = in_process(capsys, "check", write(tmp_path, study))
    assert status == 2 and "study.combin" in err and "did you mean 'combine'" in err
    big = GOOD + '\n[study]\n[[study.parameters]]\npath = "constraints.stiffness_budget"\n' \
                 'linspace = [3000.0, 5000.0, 1000000000]\n'
    status, _, err = in_process(capsys, "check", write(tmp_path, big))
    assert status == 2 and "study.parameters[0].linspace" in err and "1000000000 values" in err
    ok = big.replace("1000000000", "300")
    assert in_process(capsys, "check", write(tmp_path, ok), "--max-cases", "299")[0] == 2
    assert in_process(capsys, "check", write(tmp_path, ok), "--max-cases", "300")[0] == 0
    bad_value = GOOD + '\n[study]\n[[study.parameters]]\npath = "constraints.stiffness_budget"\n' \
                       'values = [3000.0, -1.0]\n'
    status, _, err = in_process(capsys, "check", write(tmp_path, bad_value))
    assert status == 2 and "study.parameters[0]" in err


def test_check_refuses_what_solve_cannot_take(tmp_path, capsys):
    for old, new, key in (("multistart = 2", "multistart = 2\nseed = -1", "solver.seed"),
                          ("multistart = 2", "multistart = 2\nmax_iter = 2147483648", "solver.max_iter")):
        status, _, err = in_process(capsys, "check", write(tmp_path, GOOD.replace(old, new)))
        assert status == 2 and key in err, err
    status, _, err = in_process(capsys, "check", write(tmp_path, GOOD), "--set", "fingers[9].friction=0.3")
    assert status == 2 and "fingers[9]" in err
    status, _, err = in_process(capsys, "check", write(tmp_path, GOOD), "--set", "fingers.0=1")
    assert status == 2 and "is not a key" in err
    deep = "[" * 2000 + "]" * 2000
    status, _, err = in_process(capsys, "check", write(tmp_path, GOOD), "--set", f"load.force={deep}")
    assert status == 2 and "nested too deeply" in err


@pytest.fixture
def no_solving(monkeypatch):
    """--out must be refused before anything is solved or analyzed."""
    import graspopt.analysis
    import graspopt.optimize

    def forbidden(*args, **kwargs):
        raise AssertionError("solved before --out was validated")

    monkeypatch.setattr(graspopt.optimize, "solve", forbidden)
    monkeypatch.setattr(graspopt.analysis, "analyze", forbidden)


def test_out_is_validated_before_solving(tmp_path, capsys, no_solving):
    good = write(tmp_path, GOOD, "good.toml")
    a_file = tmp_path / "a_file"
    a_file.write_text("keep me\n")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    cases = {
        str(a_file): "exists and is not a folder",
        str(a_file / "below"): "is a file, not a folder",
        str(dangling): "which does not exist",
        str(dangling / "below"): "which does not exist",
        str(tmp_path / ("x" * 300)): "more than a file system allows",
    }
    for command in ("solve", "analyze"):
        for out, fragment in cases.items():
            status, stdout, err = in_process(capsys, command, good, "--out", out)
            assert status == 2, (command, out, err)
            assert f"--out {out}" in err and fragment in err, err
    status, _, err = in_process(capsys, "solve", good, "--out", "")
    assert status == 2 and "--out" in err
    assert a_file.read_text() == "keep me\n" and not (tmp_path / "nowhere").exists()


def test_out_not_writable_is_refused(tmp_path, capsys, no_solving, monkeypatch):
    """A read-only file system (or a folder without write permission) answers no to creating anything."""
    import graspopt.results_io

    good = write(tmp_path, GOOD, "good.toml")
    folder = tmp_path / "ro"
    folder.mkdir()

    def read_only(*args, **kwargs):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(graspopt.results_io.tempfile, "mkdtemp", read_only)  # check_out_dir lives there
    status, _, err = in_process(capsys, "solve", good, "--out", folder / "sub")
    assert status == 2 and f"--out {folder / 'sub'}" in err and "Read-only file system" in err
    monkeypatch.setattr(cli.os, "access", lambda *args, **kwargs: False)
    status, _, err = in_process(capsys, "solve", good, "--out", folder)
    assert status == 2 and "not writable" in err
    assert list(folder.iterdir()) == []


def test_sigterm_during_solve_exits_143_and_removes_temporary_files(tmp_path):
    import signal
    import time

    good = write(tmp_path, GOOD.replace("multistart = 2", "multistart = 100000"), "good.toml")
    out = tmp_path / "o"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "graspopt", "solve", str(good), "--out", str(out), "--no-plot"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    try:
        assert proc.stdout.readline().startswith("solving")  # the handler is installed, the solve is running
        time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert "terminated" in err and "Traceback" not in err
    assert not out.exists() or not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_nothing_native_code_prints_reaches_stdout(tmp_path, capfd, monkeypatch):
    """Whatever IPOPT writes on file descriptor 1 during the solve goes to stderr: stdout stays JSON."""
    import graspopt.optimize

    real = graspopt.optimize.solve

    def noisy(*args, **kwargs):
        os.write(1, b"This is Ipopt version 3.x, running with linear solver MUMPS\n")
        return real(*args, **kwargs)

    monkeypatch.setattr(graspopt.optimize, "solve", noisy)
    status = cli.main(["solve", str(write(tmp_path, GOOD, "good.toml")), "--out", str(tmp_path / "o"), "--json",
                       "--no-plot"])
    out, err = capfd.readouterr()
    assert status == 0, err
    assert json.loads(out)["command"] == "solve"
    assert "This is Ipopt" in err and "This is Ipopt" not in out


def test_values_that_are_not_toml_are_refused_in_the_dict_api():
    from graspopt.problem_file import problem_file_from_dict

    data = load_problem_file(PROBLEMS / "block.toml").raw
    for value in (b"0.5", 1 + 2j, object()):
        bad = {**data, "finger_defaults": {**data["finger_defaults"], "friction": value}}
        with pytest.raises(cli.ProblemFileError) as info:
            problem_file_from_dict(bad, source="d")
        assert [e.key for e in info.value.errors] == ["finger_defaults.friction"]
        assert "expected a TOML value" in str(info.value)


def test_sigterm_while_a_file_is_written_removes_the_temporary_file(tmp_path, capsys, monkeypatch):
    """SIGTERM arrives in the middle of writing result.json: exit 143, no temporary file, no result.json."""
    import signal

    from graspopt.results_io import atomic_open

    def interrupted_write(path, data, **kwargs):
        with atomic_open(path) as handle:
            handle.write('{"partial": ')
            os.kill(os.getpid(), signal.SIGTERM)
            handle.write("true}\n")  # pragma: no cover - the handler raised before this line
        return Path(path)  # pragma: no cover

    monkeypatch.setattr("graspopt.cli_solve.write_json_atomic", interrupted_write)  # solve writes result.json
    out = tmp_path / "o"
    before = signal.getsignal(signal.SIGTERM)
    status, _, err = in_process(capsys, "solve", write(tmp_path, GOOD, "good.toml"), "--out", out, "--no-plot")
    assert status == 143 and "terminated" in err
    assert sorted(p.name for p in out.iterdir()) == []  # neither result.json nor its temporary file
    assert signal.getsignal(signal.SIGTERM) is before  # the handler is restored after the command


# ------------------------------------------------------------------------------- results as inputs (issue 14)

from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from graspopt.results_io import location_unit, wrap_angle  # noqa: E402


@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_wrap_angle_is_in_the_half_open_interval_and_a_whole_number_of_turns_away(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi < wrapped <= math.pi
    turns = (angle - wrapped) / (2 * math.pi)
    assert abs(turns - round(turns)) < 1e-9
    # the same direction: cos and sin agree
    assert math.cos(wrapped) == pytest.approx(math.cos(angle), abs=1e-9)
    assert math.sin(wrapped) == pytest.approx(math.sin(angle), abs=1e-9)


def test_wrap_angle_at_the_ends():
    assert wrap_angle(math.pi) == math.pi and wrap_angle(-math.pi) == math.pi and wrap_angle(0.0) == 0.0
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2, abs=1e-15)


def test_location_unit_of_every_shape_kind():
    """Arc-length shapes use m, the others an angle-like parameter: their period says which (a full turn is 2 pi
    for an angle; the perimeter, in m, otherwise)."""
    from graspopt.problem_file import load_problem

    seen = set()
    for source in sorted(PROBLEMS.glob("*.toml")) + sorted((PROBLEMS / "hard").glob("*.toml")):
        problem = load_problem(source)
        if problem.shape is None:
            assert location_unit(None) is None
            continue
        unit = location_unit(problem.shape)
        is_angle = math.isclose(problem.shape.period, 2 * math.pi, rel_tol=1e-12)
        if problem.shape.kind in ("rounded_rectangle", "polygon"):
            assert unit == "m", source
        else:
            assert unit == "rad" and is_angle, source
        seen.add(problem.shape.kind)
    assert {"ellipse", "rounded_rectangle"} <= seen


def test_repr_and_html_of_a_result_an_analysis_and_a_comparison(tmp_path):
    from graspopt import analyze, compare
    from graspopt.result import SolveResult, design_problem

    out = tmp_path / "o"
    assert cli.main(["solve", str(write(tmp_path, GOOD, "good.toml")), "--out", str(out), "--no-plot", "-q"]) == 0
    result = SolveResult.from_dict(read_json(out / "result.json"))
    text = repr(result)
    assert len(text) < 200 and "cli-two-fingers" in text and "optimal" in text and "stable=True" in text
    assert f"{result.min_eigenvalue:.6g}" in text
    page = result._repr_html_()
    assert page.count("<tr>") == 1 + len(result.contacts)  # the header and one row per finger
    for contact in result.contacts:
        assert f"{contact.stiffness[0]:.6g}" in page and f"{contact.force[0]:.6g}" in page
    report = analyze(design_problem(result), error_budget_samples=0)
    assert len(repr(report)) < 200 and "stable=True" in repr(report)
    assert report._repr_html_().count("<tr>") == (1 + len(report.checks)) + (1 + len(report.fingers))
    comparison = compare(design_problem(result), multistart=1)
    assert len(repr(comparison)) < 200 and "as_given=" in repr(comparison)
    html = comparison._repr_html_()
    assert html.count("<tr>") == 1 + len(comparison.designs)
    assert f"{comparison.designs['as_given'].min_eigenvalue:.6g}" in html
    # cells are escaped
    from graspopt.results_io import html_table

    assert html_table(["a<b"], [["<script>"]]) == ("<table><thead><tr><th>a&lt;b</th></tr></thead><tbody><tr>"
                                                   "<td>&lt;script&gt;</td></tr></tbody></table>")


def test_design_toml_round_trips_the_optimum_exactly(tmp_path):
    """design.toml holds every optimized value with all its digits (repr of a float), so the design read back is the
    returned grasp bit for bit."""
    from graspopt.problem import finger_contact
    from graspopt.result import SolveResult

    out = tmp_path / "o"
    assert cli.main(["solve", str(PROBLEMS / "flagship.toml"), "--out", str(out), "--no-plot", "-q",
                     "--multistart", "2"]) == 0
    result = SolveResult.from_dict(read_json(out / "result.json"))
    design = load_problem(out / "design.toml")
    for i, contact in enumerate(result.contacts):
        again = finger_contact(design, i)
        assert again.stiffness == contact.stiffness and again.force == contact.force
        assert again.stiffness_angle == contact.stiffness_angle
        np.testing.assert_allclose(again.position, contact.position, rtol=0, atol=1e-15)
    assert design.constraints == result.problem.constraints and design.load == result.problem.load


STUDY = GOOD.replace('name = "cli-two-fingers"', 'name = "cli-study"') + """
[study]
name = "cli-tiny-study"
modes = ["as_given"]
multistart = 1
[[study.parameters]]
path = "constraints.stiffness_budget"
values = [2000.0, 3000.0]
"""


def test_plot_redraws_the_sweep_figures_of_a_study_folder(tmp_path):
    pytest.importorskip("graspopt.batch")
    folder = tmp_path / "study"
    assert cli.main(["batch", str(write(tmp_path, STUDY, "study.toml")), "--out", str(folder), "-q"]) == 0
    drawn = sorted(folder.glob("sweep_*.png"))
    assert drawn, "batch drew no sweep figure"
    first = {p.name: p.read_bytes() for p in drawn}
    figs = tmp_path / "figs"
    assert cli.main(["plot", str(folder), "--out", str(figs), "-q"]) == 0
    assert {p.name: p.read_bytes() for p in sorted(figs.glob("sweep_*.png"))} == first  # the same figures
    assert cli.main(["plot", str(tmp_path / "figs"), "-q"]) == 2  # a folder without a study


def test_design_toml_of_a_budget_met_within_the_solver_tolerance_loads(tmp_path):
    """An active stiffness budget is met by the returned point only within IPOPT's tolerance: a sum 1e-9 over the
    budget is still the optimum, and its design.toml must load (the budget set to the design's sum); a sum 1e-3
    over is not met, and loading the design says so, naming the key."""
    from dataclasses import replace

    from graspopt.problem_file import ProblemFileError, problem_to_toml
    from graspopt.result import SolveResult, design_problem

    out = tmp_path / "o"
    assert cli.main(["solve", str(write(tmp_path, GOOD, "good.toml")), "--out", str(out), "--no-plot", "-q"]) == 0
    result = SolveResult.from_dict(read_json(out / "result.json"))
    total = sum(c.stiffness[0] + c.stiffness[1] for c in result.contacts)  # hand sum: s_x + s_y of every finger
    for excess, loads in ((1e-9, True), (1e-3, False)):
        problem = result.problem.replace(constraints=replace(result.problem.constraints,
                                                             stiffness_budget=total / (1 + excess)))
        path = tmp_path / f"design-{excess:g}.toml"
        path.write_text(problem_to_toml(design_problem(replace(result, problem=problem))))
        if loads:
            design = load_problem(path)
            assert total <= design.constraints.stiffness_budget <= total * (1 + 1e-11)
            assert "constraints.stiffness_budget set to the design's own value" in design.description
        else:
            with pytest.raises(ProblemFileError, match="constraints.stiffness_budget"):
                load_problem(path)
