"""The scripts in examples/ run (small multistart, in temporary directories) and print what they claim.

Each script is run as a user would run it (a subprocess, cwd a temporary directory). Its printed numbers are
checked against facts that do not come from the script: bounds that follow from the closed forms (with rolling
fingers ``lambda_min(D H D) <= (H11 + H22)/2 = sum_k (s_xk + s_yk)/2``, and ``H^fs <= H^fr``, eq. (24)), the
ordering of nested feasible sets, and the study's SQLite store read directly.
"""

from __future__ import annotations

import importlib.util
import math
import re
import sqlite3
import subprocess
import sys
from pathlib import Path

import matplotlib.figure
import matplotlib.pyplot as plt
import numpy as np
import pytest

from graspopt import Contact, Ellipse, Load, grasp_gradient_hessian
from graspopt.conventions import scaled_stiffness

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
RTOL = 1e-6  # IPOPT's tolerance on the scaled NLP (docs/optimizer.md): values agree to about tol * s_ref


def run(script: str, *args: str, cwd: Path) -> str:
    proc = subprocess.run([sys.executable, str(EXAMPLES / script), *args], cwd=cwd, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc.stdout


def table(text: str, columns: int) -> list[list[str]]:
    """Rows of exactly ``columns`` whitespace-separated fields whose first field is a number."""
    rows = []
    for line in text.splitlines():
        fields = line.split()
        if len(fields) == columns and re.fullmatch(r"-?\d+(\.\d+)?", fields[0]):
            rows.append(fields)
    return rows


def test_there_are_at_least_five_examples_and_each_is_tested():
    scripts = sorted(p.name for p in EXAMPLES.glob("*.py"))
    assert len(scripts) >= 5
    source = Path(__file__).read_text(encoding="utf-8")
    for name in scripts:
        assert f'"{name}"' in source, f"{name} is not run by tests/test_examples.py"


def test_01_problem_in_code(tmp_path):
    out = run("01_problem_in_code.py", "--multistart", "2", cwd=tmp_path)
    lam = float(re.search(r"min eigenvalue of D H D ([\d.]+) N/m", out).group(1))
    assert "status optimal" in out and "stable True" in out
    rows = table(out, 6)
    assert len(rows) == 3
    # rebuild the printed design from the problem the docstring describes and check it with the closed forms
    shape, weight = Ellipse(semi_axes=(0.06, 0.035)), 0.3 * 9.81
    contacts = []
    for r in rows:
        t, sx, sy, fx, fy = (float(v) for v in r[1:6])
        position, angle, kappa_o = shape.contact_frame(t)
        contacts.append(Contact(position=tuple(position), angle=float(angle), object_curvature=float(kappa_o),
                                finger_curvature=100.0, stiffness=(sx, sy), force=(fx, fy), mode="rolling"))
        assert 50.0 <= sx <= 2000.0 and 50.0 <= sy <= 2000.0
        assert fx <= -0.1 + 1e-6 and abs(fy) <= 0.5 * -fx + 1e-6  # pushes, inside the friction cone
    G, H = grasp_gradient_hessian(contacts, Load(force=(0.0, -weight)))
    assert np.max(np.abs(G)) <= 1e-5 * weight  # equilibrium (eq. (12)) of the printed forces
    lam_check = np.linalg.eigvalsh(scaled_stiffness(H, shape.characteristic_length))[0]
    assert lam_check == pytest.approx(lam, rel=1e-6)
    used = sum(sum(c.stiffness) for c in contacts)
    assert used <= 3000.0 * (1 + RTOL)  # the budget
    assert lam <= used / 2 * (1 + RTOL)  # all fingers rolling: lambda_min <= (H11 + H22)/2


def test_02_parameter_sweep(tmp_path):
    out = run("02_parameter_sweep.py", "--multistart", "2", "--points", "4", cwd=tmp_path)
    rows = table(out, 5)
    assert len(rows) == 4
    budgets = [float(r[0]) for r in rows]
    assert budgets == pytest.approx([1000.0, 2000.0, 3000.0, 4000.0])
    values = [float(r[2]) for r in rows]
    assert all(r[1] == "optimal" for r in rows)
    for budget, lam, used in zip(budgets, values, (float(r[3]) for r in rows), strict=True):
        assert used <= budget * (1 + RTOL) + 0.1
        # sliding finger 0 only lowers H (H^fs <= H^fr), so the rolling bound still holds
        assert lam <= used / 2 + 1e-3
    # a larger budget enlarges the feasible set (and the sweep is warm-started from the previous optimum)
    assert all(b >= a * (1 - RTOL) for a, b in zip(values, values[1:], strict=False))


def test_03_rolling_vs_sliding(tmp_path):
    out = run("03_rolling_vs_sliding.py", "--multistart", "2", cwd=tmp_path)
    rows = {line.split()[0]: line.split() for line in out.splitlines()
            if len(line.split()) == 5 and line.split()[0] in ("rolling", "sliding", "as_given")}
    assert set(rows) == {"rolling", "sliding", "as_given"}
    value = {name: float(r[2]) for name, r in rows.items()}
    # every sliding design is feasible for the rolling problem (f_y = 0 is in the cone, H^fs <= H^fr)
    assert value["rolling"] >= value["sliding"] * (1 - RTOL)
    assert value["as_given"] >= value["sliding"] * (1 - RTOL)
    for name, r in rows.items():
        if_rolling, if_sliding = float(r[3]), float(r[4])
        if not math.isnan(if_sliding):
            assert if_sliding <= if_rolling * (1 + RTOL) + 1e-9, name  # eq. (24): H^fr - H^fs is PSD
    gain = float(re.search(r"allow ([\d.]+) N/m more", out).group(1))
    assert gain == pytest.approx(value["rolling"] - value["sliding"], abs=2e-3)


def test_04_study_from_python(tmp_path):
    out_dir = tmp_path / "study"
    args = ("--out", str(out_dir), "--multistart", "2", "--workers", "1")
    first = run("04_study_from_python.py", *args, cwd=tmp_path)
    assert "6 cases planned, 6 stored now, 0 failed" in first
    rows = table(first, 5)
    assert len(rows) == 6 and all(r[2] == "optimal" for r in rows)
    by_case = {(float(r[0]), r[1]): float(r[3]) for r in rows}
    assert {w for w, _ in by_case} == {-0.5, -1.962, -4.0}
    for weight in (-0.5, -1.962, -4.0):
        # all-sliding designs are feasible as given (rolling fingers with f_y = 0): never stiffer
        assert by_case[(weight, "as_given")] >= by_case[(weight, "sliding")] * (1 - RTOL)
    with sqlite3.connect(out_dir / "study.sqlite") as conn:  # the store itself, not the script's view of it
        stored = conn.execute("SELECT mode, status, min_eigenvalue FROM cases").fetchall()
    assert len(stored) == 6
    for mode, status, lam in stored:
        assert status == "optimal"
        assert any(m == mode and abs(v - lam) <= 5e-5 for (_, m), v in by_case.items())
    second = run("04_study_from_python.py", *args, cwd=tmp_path)  # resumable: nothing left to run
    assert "6 cases planned, 0 stored now, 0 failed" in second
    assert table(second, 5) == rows


def test_05_plot_into_axes(tmp_path, monkeypatch):
    """Run in-process to read the figure back from its artists (the numbers shown come from the result)."""
    spec = importlib.util.spec_from_file_location("example_05", EXAMPLES / "05_plot_into_axes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    saved = []
    original = matplotlib.figure.Figure.savefig

    def keep(self, *args, **kwargs):
        saved.append(self)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "panels.png"
    assert module.main(["--out", str(out), "--multistart", "2"]) == 0
    assert out.is_file() and plt.imread(out).shape[:2] == (7 * 120, 12 * 120)
    (fig,) = saved
    grasp_ax, sweep_ax, *mode_axes = fig.axes[:5]
    assert len(mode_axes) == 3
    lam = float(re.search(r"lambda_min = ([\d.]+) N/m", grasp_ax.get_title()).group(1))
    assert grasp_ax.get_aspect() == 1.0
    # the modes' titles give the eigenvalues of D H D; the smallest is the grasp's lambda_min
    mode_values = [float(re.search(r"= ([\d.]+) N/m", ax.get_title()).group(1)) for ax in mode_axes]
    assert mode_values == sorted(mode_values)
    assert mode_values[0] == pytest.approx(lam, abs=0.51)  # titles: four significant digits
    lines = {line.get_gid(): line for line in sweep_ax.get_lines() if line.get_gid()}
    assert {"sweep-as given", "sweep-sliding"} <= set(lines)
    assert list(lines["sweep-as given"].get_xdata()) == [0.005, 0.01, 0.02]
    given, sliding = lines["sweep-as given"].get_ydata(), lines["sweep-sliding"].get_ydata()
    assert given[1] == pytest.approx(lam, rel=1e-4)  # r = 10 mm is the flagship's own tip
    assert all(g >= s * (1 - RTOL) for g, s in zip(given, sliding, strict=True))
    plt.close("all")
