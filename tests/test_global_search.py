"""Prototype global strategies (graspopt/search.py): the building blocks against hand computations, and
the strategies against the independent brute-force reference (tests/data/global_reference.json)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspopt import search as gs
from graspopt.certify import FixedLocationSDP
from graspopt.problem_file import load_problem
from graspopt.shapes import RoundedRectangle

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = json.loads((ROOT / "tests" / "data" / "global_reference.json").read_text())["problems"]


def test_halton_first_points_by_hand():
    # radical inverse of 1, 2, 3, 4 in base 2: 1/2, 1/4, 3/4, 1/8; in base 3: 1/3, 2/3, 1/9, 4/9;
    # in base 5: 1/5, 2/5, 3/5, 4/5
    expected = np.array([[1 / 2, 1 / 3, 1 / 5], [1 / 4, 2 / 3, 2 / 5], [3 / 4, 1 / 9, 3 / 5], [1 / 8, 4 / 9, 4 / 5]])
    np.testing.assert_allclose(gs.halton(4, 3), expected, rtol=0, atol=1e-15)


@settings(max_examples=30, deadline=None)
@given(n=st.integers(1, 64), d=st.integers(1, 5), seed=st.integers(0, 2**31 - 1))
def test_shifted_halton_stays_in_the_unit_cube_and_is_a_shift(n, d, seed):
    plain, shifted = gs.halton(n, d), gs.halton(n, d, seed)
    assert shifted.shape == (n, d)
    assert np.all((shifted >= 0) & (shifted < 1))
    # a Cranley-Patterson rotation: the difference to the plain sequence is one constant per column (mod 1)
    delta = (shifted - plain) % 1.0
    spread = np.minimum(np.ptp(delta, axis=0), 1 - np.ptp(delta, axis=0))
    assert np.all(spread < 1e-12)


def test_halton_rejects_bad_sizes():
    with pytest.raises(ValueError, match="n"):
        gs.halton(-1, 2)
    with pytest.raises(ValueError, match="d"):
        gs.halton(3, 13)


def test_cluster_optima_by_value_and_place():
    ranges = ((0, 0.0, 1.0), (1, 0.0, 2.0))
    points = [
        (100.0, (0.5, 1.0)),
        (100.0 * (1 + 5e-7), (0.5004, 1.0)),  # same value (5e-7 rel), 4e-4 of the range away: same optimum
        (100.0, (0.9, 1.0)),  # same value elsewhere: a distinct (symmetric) optimum
        (99.0, (0.5, 1.0)),  # same place, a different value: distinct
        (100.0 * (1 - 2e-7), None),  # value only: joins the best by value
    ]
    optima = gs.cluster_optima(points, ranges)
    assert [o.n_starts for o in optima] == [3, 1, 1]
    assert optima[0].value == pytest.approx(100.0 * (1 + 5e-7), rel=1e-15)
    assert optima[0].locations == (0.5004, 1.0)
    assert optima[1].locations == (0.9, 1.0) and optima[2].value == 99.0


def test_summary_line_counts():
    r = gs.GlobalResult(best=None, local_optima=(gs.LocalOptimum(2.0, None, 9), gs.LocalOptimum(1.0, None, 6),
                                                 gs.LocalOptimum(0.5, None, 5)),
                        n_starts=20, n_reached_best=9, n_screened=0, sdp_value=None, sdp_agrees=None,
                        strategy="multistart", time=0.0)
    assert r.summary() == "best of 3 local optima, reached from 9 of 20 starts"
    assert math.isnan(r.value)


def test_free_location_ranges_stay_in_the_initial_piece():
    problem = load_problem(ROOT / "problems" / "hard" / "rounded_rectangle.toml")
    shape = problem.shape
    assert isinstance(shape, RoundedRectangle)
    for k, lo, hi in gs.free_location_ranges(problem):
        a, b = shape.piece_bounds(problem.fingers[k].location.value[0])
        assert a <= lo < hi <= b
    flagship = load_problem(ROOT / "problems" / "flagship.toml")
    assert gs.free_location_ranges(flagship)[0] == (0, 0.6707963267948966, 3.0707963267948966)


def test_with_start_clips_to_the_bounds_and_keeps_fixed_values():
    problem = load_problem(ROOT / "problems" / "flagship.toml")
    new = gs.with_start(problem, [10.0, None, 5.0], stiffness=[(1e4, 10.0)] * 3, forces=[(-3.0, 9.0)] * 3)
    f0, f1, f2 = new.fingers
    assert f0.location.value == (3.0707963267948966,) and f2.location.value == (5.0,)
    assert f1.location.value == problem.fingers[1].location.value
    assert f0.stiffness.value == (2000.0, 50.0) and f1.force.value == (-3.0, 5.0)
    assert f0.location.lower == problem.fingers[0].location.lower


def test_screen_and_refine_reaches_the_reference_on_the_flagship_and_checks_the_sdp():
    problem = load_problem(ROOT / "problems" / "flagship.toml")
    ref = REFERENCE["flagship"]["reference"]
    result = gs.screen_and_refine(problem, seed=0, n_screen=16, max_refine=3)
    assert result.best is not None and result.best.success
    assert abs(result.value - ref) <= 1e-6 * abs(ref)
    assert result.sdp_agrees is True
    # the SDP value reported is the SDP at the returned locations (recomputed here)
    cert = FixedLocationSDP(problem).solve(result.best.locations)
    assert result.sdp_value == pytest.approx(cert.min_eigenvalue, rel=1e-9)
    # bookkeeping: the best optimum's count is the number of starts reaching the best
    assert result.local_optima[0].n_starts == result.n_reached_best >= 1
    assert sum(o.n_starts for o in result.local_optima) <= result.n_starts <= 3
    assert result.n_screened == 17


def test_strategy_arguments_are_checked():
    problem = load_problem(ROOT / "problems" / "flagship.toml")
    with pytest.raises(ValueError, match="max_refine"):
        gs.screen_and_refine(problem, max_refine=0)
