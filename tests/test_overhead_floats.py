"""The float fast paths of one solve call and of a result's verdict give numpy's and contact_terms' bits.

Each shortcut (issue 16 item 2) is checked against the computation it replaces, written out here: the grasp's G and
H summed from :func:`graspopt.mechanics.contact_terms`, the magnitude summed from
:func:`graspopt.mechanics.contact_hessian_magnitude`, the scale-free definiteness rule as numpy expressions, the
polish's NaN-aware maximum as ``np.abs(...).max()``, and the JSON of arrays and number dicts as
:func:`graspopt.results_io.json_number` per entry.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import graspopt.optimize as optimize
from graspopt import conventions, mechanics
from graspopt.checks import constraint_rows
from graspopt.examples import flagship_problem
from graspopt.keypaths import format_path
from graspopt.model import Contact, Load
from graspopt.optimize import StructureError
from graspopt.problem import SolverOptions, Variable
from graspopt.result import _array_to_json
from graspopt.results_io import json_number

_finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@st.composite
def _contacts(draw):
    out = []
    for _ in range(draw(st.integers(1, 4))):
        mode = draw(st.sampled_from(["rolling", "sliding"]))
        out.append(Contact(position=(draw(st.floats(-0.5, 0.5)), draw(st.floats(-0.5, 0.5))),
                           angle=draw(st.floats(-7.0, 7.0)), object_curvature=draw(st.floats(-50.0, 80.0)),
                           finger_curvature=draw(st.floats(60.0, 500.0)),
                           stiffness=(draw(st.floats(1e-3, 5e3)), draw(st.floats(1e-3, 5e3))),
                           force=(-draw(st.floats(1e-6, 20.0)), 0.0 if mode == "sliding" else draw(st.floats(-5, 5))),
                           stiffness_angle=draw(st.floats(-4.0, 4.0)), mode=mode, friction=0.5))
    return out


_loads = st.one_of(st.none(), st.builds(lambda fx, fy, qx, qy, m: Load(force=(fx, fy), point=(qx, qy), moment=m),
                                        _finite, _finite, st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)))


def _reference_gh(contacts, load):
    """G = G_e + sum G_k, H = H_e + sum H_k from contact_terms, entry by entry (eq. (12))."""
    G, H = mechanics._load_sums(load)
    for c in contacts:
        Gk, Hk = mechanics.contact_terms(*mechanics.contact_parameters(c), sliding=c.mode == "sliding")
        G = [G[i] + float(Gk[i]) for i in range(3)]
        H = [[H[i][j] + float(Hk[i][j]) for j in range(3)] for i in range(3)]
    return np.array(G), np.array(H)


@settings(max_examples=300, deadline=None)
@given(contacts=_contacts(), load=_loads)
def test_float_grasp_terms_equal_contact_terms_bit_for_bit(contacts, load):
    G, H = mechanics.grasp_gradient_hessian(contacts, load)
    G_ref, H_ref = _reference_gh(contacts, load)
    assert np.array_equal(G, G_ref) and np.array_equal(H, H_ref)
    assert np.array_equal(optimize._grasp_gradient(contacts, load), G_ref)


@settings(max_examples=300, deadline=None)
@given(contacts=_contacts(), load=_loads)
def test_float_magnitude_equals_the_sum_of_contact_magnitudes(contacts, load):
    M = np.zeros((3, 3))
    if load is not None:
        M[2, 2] = abs(load.force[0] * load.point[0]) + abs(load.force[1] * load.point[1])
    for c in contacts:
        M = M + mechanics.contact_hessian_magnitude(c)
    assert np.array_equal(mechanics.grasp_hessian_magnitude(contacts, load), M)


def _reference_margin(H):
    if not np.all(np.isfinite(H)):
        return math.nan
    d = np.diag(H)
    if np.any(d <= 0):
        return -math.inf
    s = 1.0 / np.sqrt(d)
    A = H * s[:, None] * s[None, :]
    return float(np.linalg.eigvalsh(0.5 * (A + A.T))[0])


def _reference_noise(H, M):
    M, d = np.abs(M), np.diag(H)
    if not (np.all(np.isfinite(M)) and np.all(np.isfinite(d))) or np.any(d <= 0):
        return math.inf
    s = 1.0 / np.sqrt(d)
    A = M * s[:, None] * s[None, :]
    return float(conventions.ROUNDING_RTOL * np.linalg.eigvalsh(0.5 * (A + A.T))[-1])


def test_the_3x3_definiteness_rule_equals_the_numpy_expressions():
    rng = np.random.default_rng(11)
    for _ in range(3000):
        B = rng.normal(size=(3, 3)) * 10 ** rng.uniform(-5, 5, size=(3, 3))
        H = B @ B.T if rng.random() < 0.7 else B + B.T
        if rng.random() < 0.1:
            H[rng.integers(3), rng.integers(3)] = rng.choice([np.nan, np.inf, -1.0, 0.0])
        M = np.abs(rng.normal(size=(3, 3))) * 10 ** rng.uniform(-5, 5)
        if rng.random() < 0.05:
            M[0, 1] = np.inf
        a, b = conventions.definiteness_margin(H), _reference_margin(H)
        assert a == b or (math.isnan(a) and math.isnan(b))
        assert conventions.definiteness_noise(H, M) == _reference_noise(H, M)


def test_the_polish_maximum_is_numpys_including_nan():
    rng = np.random.default_rng(4)
    for _ in range(500):
        v = rng.normal(size=int(rng.integers(1, 6)))
        if rng.random() < 0.3:
            v[rng.integers(len(v))] = np.nan
        got, want = optimize._max_abs(v.tolist()), float(np.abs(v).max())
        assert got == want or (math.isnan(got) and math.isnan(want))


def test_array_json_equals_json_number_per_entry():
    def reference(a):
        a = np.asarray(a, dtype=float)
        return json_number(a) if a.ndim == 0 else [reference(x) for x in a]

    for a in (np.array([1.0, np.nan, np.inf, -np.inf, -0.0, 3]), np.arange(9.0).reshape(3, 3), np.float64(2.5)):
        assert _array_to_json(a) == reference(a)
        assert str(_array_to_json(a)) == str(reference(a))  # -0.0 and the types too


def test_constraint_row_names_are_the_key_paths():
    problem = flagship_problem()
    result = optimize.solve(problem, multistart=1)
    rows = constraint_rows(problem, result.contacts, result.locations)
    bound_rows = [r.name for r in rows if r.group == "bounds"]
    assert bound_rows and all(name.startswith(tuple(format_path("fingers", k) + "." for k in range(3)))
                              for name in bound_rows)


def test_the_results_row_verdicts_are_the_constraint_rows_properties():
    """residuals, residual_groups and active_constraints of a result: ConstraintRow's own properties of the rows
    recomputed at the returned contacts (the optimizer reads the rows as tuples and inlines max/min)."""
    base = flagship_problem()
    cases = [base, base.replace(load=Load(force=(0.0, -40.0))),
             base.replace(solver=SolverOptions(max_iter=3, multistart=1))]
    cases.append(base.replace(constraints=replace(base.constraints, stiffness_budget=400.0)))
    for problem in cases:
        for method in ("ipopt", "sqp"):
            result = optimize.GraspOptimizer(problem).solve(problem, multistart=2, method=method)
            rows = constraint_rows(problem, result.contacts, result.locations)
            assert result.residuals == {r.name: r.violation for r in rows}
            groups = {}
            for r in rows:
                groups[r.group] = max(groups.get(r.group, 0.0), r.relative_violation)
            assert result.residual_groups == groups
            assert result.active_constraints == tuple(r.name for r in rows if r.active)
            if any(r.relative_violation > 1e-6 for r in rows):  # a violated point is never reported a success
                assert not result.success


def test_the_structure_check_after_a_match_still_rejects_another_structure():
    """The check is skipped only for the very (frozen) objects structure_key read at the last match."""
    problem = flagship_problem()
    opt = optimize.GraspOptimizer(problem)
    opt._check_structure(problem)
    opt._check_structure(problem.replace(name="renamed", load=Load(force=(0.0, -0.2))))  # the same structure
    f0 = problem.fingers[0]
    other = problem.replace(fingers=(replace(f0, stiffness=Variable.fixed(f0.stiffness.value)),) + problem.fingers[1:])
    with pytest.raises(StructureError):
        opt._check_structure(other)
    opt._check_structure(problem)


def test_stable_is_computed_once_per_result_and_equals_the_rule():
    """SolveResult.stable is cached per result: the definiteness rule runs once however often it is read (a study
    row and to_dict both read it), its value is the rule's, a pickled copy and a replaced result agree."""
    import dataclasses
    import pickle
    from pathlib import Path
    from unittest import mock

    import graspopt
    from graspopt import result as result_module
    from graspopt.conventions import is_positive_definite
    from graspopt.mechanics import grasp_hessian_magnitude

    problem = graspopt.load_problem(Path(__file__).resolve().parents[1] / "problems" / "flagship.toml")
    res = graspopt.solve(problem, multistart=1)
    with mock.patch.object(result_module, "is_positive_definite", wraps=result_module.is_positive_definite) as spy:
        first = res.stable
        res.to_dict()
        assert res.stable is first
        assert spy.call_count == 1
    assert first is is_positive_definite(res.H, magnitude=grasp_hessian_magnitude(res.contacts, problem.load))
    assert pickle.loads(pickle.dumps(res)).stable is first
    # a result with H replaced by an indefinite matrix is a new object: its verdict is computed afresh
    indefinite = dataclasses.replace(res, H=-res.H)
    assert first is True and indefinite.stable is False


def test_free_key_paths_are_cached_per_finger_spec_and_index():
    """finger_values' free key paths come from a cache keyed by the finger spec: the same spec at another index
    gets that index's paths, and a spec with other bounds gets its own (written out by hand)."""
    import dataclasses

    from graspopt import result as result_module
    from graspopt.problem import Variable

    # problems/flagship.toml: a free location, stiffness in [50, 2000]^2, force in [-10, -0.1] x [-5, 5] (both
    # components have bounds that differ; the sliding mode holding f_y at 0 is not a property of the spec)
    spec = graspopt_flagship_finger()
    first = result_module._free_paths(0, spec)
    assert first == ("fingers[0].location", "fingers[0].stiffness[0]", "fingers[0].stiffness[1]",
                     "fingers[0].force[0]", "fingers[0].force[1]")
    assert result_module._free_paths(2, spec) == tuple(p.replace("[0].", "[2].", 1) for p in first)
    fixed = dataclasses.replace(spec, force=Variable.fixed(tuple(spec.force.value)))
    assert result_module._free_paths(0, fixed) == first[:3]


def graspopt_flagship_finger():
    from pathlib import Path

    import graspopt

    return graspopt.load_problem(Path(__file__).resolve().parents[1] / "problems" / "flagship.toml").fingers[0]
