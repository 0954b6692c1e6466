"""The brute-force global reference (tests/data/global_reference.json, built by
benchmarks/build_global_reference.py: SDP product grids over the free locations, Nelder-Mead on the SDP value,
NLP refinement) is reproducible, and how often the default ``graspopt.solve(problem, seed=s)`` (method "auto",
strategy "adaptive": graspopt/multistart.py) reaches it.

Issue 17's target is that every seed 0..29 reaches the reference within 1e-6 relative. Where the default does
not, the case is ``xfail(strict=False)`` with the measured count. A seed that *beats* the reference means the
reference is wrong: that check is strict.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from graspopt.certify import FixedLocationSDP
from graspopt.optimize import solve
from graspopt.problem_file import load_problem

ROOT = Path(__file__).resolve().parents[1]
DATA = json.loads((ROOT / "tests" / "data" / "global_reference.json").read_text())
REFERENCE = DATA["problems"]
RTOL = 1e-6
SEEDS = range(30)

_spec = importlib.util.spec_from_file_location("build_global_reference",
                                               ROOT / "benchmarks" / "build_global_reference.py")
builder = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(builder)

#: Measured with the default solve (seeds 0..29) where it falls short: name -> seeds reaching the reference. (Before
#: the adaptive SQP search, IPOPT on exactly 20 starts: hard-rounded-rectangle 25, hard-superellipse-heavy 9,
#: hard-superellipse-sliding 20.)
MEASURED_SHORTFALL: dict[str, int] = {}


def problem_of(name: str):
    return load_problem(ROOT / REFERENCE[name]["file"])


def test_reference_covers_the_catalog_and_the_hard_set():
    # a [robust] problem maximizes the worst case, not the nominal value the reference is for
    files = [p for p in sorted((ROOT / "problems").glob("*.toml"))
             if not {"study", "robust"} & set(tomllib.loads(p.read_text()))]
    files += sorted((ROOT / "problems" / "hard").glob("*.toml"))
    assert len(list((ROOT / "problems" / "hard").glob("*.toml"))) >= 5
    names = {load_problem(p).name for p in files}
    assert names == set(REFERENCE)
    for name, entry in REFERENCE.items():
        assert entry["reference"] is not None and math.isfinite(entry["reference"]), name
        assert entry["method"], name
        if entry["free_fingers"]:
            assert entry["n_grid"] == entry["points_per_location"] ** len(entry["free_fingers"])
            assert entry["candidates"], name


def test_local_maxima_on_a_hand_grid():
    v = np.array([[1.0, 2.0, 1.0], [0.0, 1.0, 3.0], [np.nan, 0.5, 2.5]])
    # 3.0 at (1, 2) is the best; 2.0 at (0, 1) has the neighbour 3.0 (diagonal): not a maximum; the NaN cell
    # is skipped; 0.5 at (2, 1) has 1.0 above it
    assert builder.local_maxima(v) == [(1, 2)]
    w = np.array([3.0, 1.0, 2.0, 2.0, 0.0])
    assert builder.local_maxima(w) == [(0,), (2,), (3,)]  # ties are both kept


def test_grid_size_rule():
    assert builder.grid_size(2, 4096) == 64
    assert builder.grid_size(3, 4096) == 16
    assert builder.grid_size(4, 4096) == 8
    assert builder.grid_size(7, 100) == 3


def _sdp_rtol(cert) -> float:
    """Clarabel solves to 1e-9 gaps; where it reports "optimal_inaccurate" (status "acceptable", e.g. three
    sliding fingers, whose normal forces equilibrium fixes) repeated solves differ by ~1e-7 relative: there the
    comparison is at the issue's 1e-6."""
    return 1e-8 if cert.status == "optimal" else RTOL


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_reference_is_reproducible(name):
    """SDP re-solved at the stored grid cells and at the reference locations gives the stored numbers."""
    entry, problem = REFERENCE[name], problem_of(name)
    sdp = FixedLocationSDP(problem)
    free = entry["free_fingers"]
    if not free:
        cert = sdp.solve()
        assert cert.success
        assert cert.min_eigenvalue == pytest.approx(entry["reference"], rel=_sdp_rtol(cert))
        return
    assert builder.free_fingers(problem) == free
    assert [list(builder.location_range(problem, k)) for k in free] == entry["ranges"]
    axes = [np.linspace(lo, hi, entry["points_per_location"]) for lo, hi in entry["ranges"]]
    cells = [entry["grid_best"]] + [{"index": c["grid_index"], "value": c["grid_value"]}
                                    for c in entry["candidates"][:3]]
    for cell in cells:
        point = [axes[j][i] for j, i in enumerate(cell["index"])]
        value, cert = builder.sdp_value(sdp, problem, free, point)
        assert value == pytest.approx(cell["value"], rel=_sdp_rtol(cert)), cell["index"]
    # the reference is attained: the SDP at its locations (the global optimum there) matches it. At an optimum
    # the SDP is degenerate (repeated eigenvalues, forces on bounds): repeated Clarabel solves there differ by up
    # to 3e-8 relative (flagship-sliding, measured), so the comparison is at the 1e-6
    cert = sdp.solve(entry["reference_locations"])
    assert cert.success
    assert cert.min_eigenvalue == pytest.approx(entry["sdp_at_reference"], rel=RTOL)
    assert abs(cert.min_eigenvalue - entry["reference"]) <= RTOL * abs(entry["reference"])
    # and no candidate's NLP or SDP refinement beat it
    for c in entry["candidates"]:
        for key in ("sdp_refined_value", "nlp_value"):
            if c[key] is not None:
                assert c[key] <= entry["reference"]


@pytest.mark.slow
def test_one_sdp_refinement_is_reproducible():
    """Nelder-Mead on the SDP value from the flagship's best grid cell lands on the stored refined value."""
    entry, problem = REFERENCE["flagship"], problem_of("flagship")
    cand = entry["candidates"][0]
    sdp = FixedLocationSDP(problem)
    x, v = builder.refine_sdp(problem, sdp, entry["free_fingers"], entry["ranges"], cand["grid_locations"])
    assert v == pytest.approx(cand["sdp_refined_value"], rel=1e-8)
    # (the locations are not compared: the flagship's optimum is a ridge, Nelder-Mead's end point on it is not
    # unique to better than a few 0.01 rad while the value is)
    lo, hi = np.array(entry["ranges"]).T
    assert np.all((x >= lo) & (x <= hi))


@functools.cache
def default_values(name: str) -> tuple[float, ...]:
    problem = problem_of(name)
    return tuple(solve(problem, seed=s).min_eigenvalue for s in SEEDS)


def _reaches(values, ref) -> int:
    return sum(1 for v in values if math.isfinite(v) and v >= ref - RTOL * abs(ref))


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_no_seed_beats_the_reference(name):
    ref = REFERENCE[name]["reference"]
    values = default_values(name)
    assert max(v for v in values if math.isfinite(v)) <= ref + RTOL * abs(ref)


def _seed_cases():
    for name in sorted(REFERENCE):
        if name in MEASURED_SHORTFALL:
            reason = (f"the default solve reaches the reference from {MEASURED_SHORTFALL[name]} of 30 seeds "
                      "(issue 17)")
            yield pytest.param(name, marks=pytest.mark.xfail(strict=False, reason=reason))
        else:
            yield name


@pytest.mark.slow
@pytest.mark.parametrize("name", list(_seed_cases()))
def test_default_solve_reaches_the_reference_from_every_seed(name):
    ref = REFERENCE[name]["reference"]
    values = default_values(name)
    reached = _reaches(values, ref)
    print(f"{name}: {reached} of {len(values)} seeds reach {ref:.10g} N/m within {RTOL:g}")
    assert reached == len(values)
