"""The buffered CasADi evaluations and float arithmetic of one solve call give the numbers the DM calls and numpy
arithmetic they replace give (issue 16 item 2, issue 17: Python cost per start).

The references are written out here: each nlpsol / Function called the ordinary way with DMs, the grasp's G and H
as the sum of the per-contact numpy arrays, and numpy's sin/cos.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import graspopt.optimize as optimize
from graspopt import mechanics
from graspopt.conventions import Status
from graspopt.examples import flagship_problem
from graspopt.mechanics import contact_gradient_hessian, grasp_gradient_hessian, load_gradient_hessian
from graspopt.model import Contact, Load
from graspopt.optimize import GraspOptimizer


def _prepared(method="sqp"):
    """An optimizer after one solve (its solvers and cached DMs made) and that call's DMs of p and the bounds."""
    problem = flagship_problem(multistart=2)
    opt = GraspOptimizer(problem)
    opt.solve(problem, method=method, strategy="multistart")
    dms = {name: hit[1] for name, hit in opt._dm_cache.items()}
    return problem, opt, dms


def _starts(opt, dms, n, seed=3):
    p, lo, hi = (np.array(dms[k].nonzeros()) for k in ("p", "lbx", "ubx"))
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        z = np.clip(np.where(np.isfinite(lo), lo, -1.0) + rng.random(len(lo)) * np.minimum(hi - lo, 2.0), lo, hi)
        try:
            out.append(opt.complete_start(z, p, lo))
        except np.linalg.LinAlgError:
            continue
    return p, lo, out


@pytest.mark.parametrize("which", ["sqp", "ipopt"])
def test_a_buffered_solve_equals_the_dm_call(which):
    """Every output of the nlpsol, its return status and iteration count: bit for bit, from several starts."""
    _, opt, dms = _prepared()
    solver = opt.sqp_solver() if which == "sqp" else opt.ipopt_solver()
    buffered = optimize._Buffered(solver)
    _, _, starts = _starts(opt, dms, 4)
    for x0 in starts:
        sol = solver(x0=ca.DM(x0), **dms)
        stats = solver.stats()
        for name in ("p", "lbx", "ubx", "lbg", "ubg"):
            buffered.inputs[name][:] = dms[name].nonzeros()
        buffered.inputs["x0"][:] = x0
        buffered.inputs["lam_x0"][:] = buffered.inputs["lam_g0"][:] = 0.0
        assert buffered()
        for name in solver.name_out():
            assert np.array_equal(buffered.outputs[name], np.array(sol[name].nonzeros()), equal_nan=True), name
        got = buffered.buffer.stats()
        assert (got["return_status"], got["iter_count"]) == (stats["return_status"], stats["iter_count"])


def test_buffered_start_point_m_and_unpack_equal_the_dm_calls():
    problem, opt, dms = _prepared()
    p, lo, starts = _starts(opt, dms, 5)
    for x in starts:
        ref_M = np.array(opt._aux_M(x=ca.DM(x), p=dms["p"])["M"].full())
        assert np.array_equal(opt._M_at(x, p), ref_M)
        out = opt._start_point(x=ca.DM(x), p=dms["p"], lo=dms["lbx"])
        # the one-call start: its design part and M, as the DM call gives them
        z = x.copy()
        buffered = opt._buffered(opt._start_point)
        buffered.inputs["x"][:], buffered.inputs["p"][:], buffered.inputs["lo"][:] = z, p, lo
        assert buffered()
        assert np.array_equal(buffered.outputs["x0"], np.array(out["x0"].nonzeros()))
        assert np.array_equal(buffered.outputs["M"].reshape(3, 3).T, np.array(out["M"].full()))
    context = optimize._Context(opt, problem, optimize._scales(problem), p, lo, np.array(dms["ubx"].nonzeros()),
                                np.array(dms["lbg"].nonzeros()), np.array(dms["ubg"].nonzeros()), 0, 0.0)
    for x in starts:
        ref = np.array(opt._unpack(x=ca.DM(x), p=dms["p"])["values"].full())
        assert np.array_equal(context.design_values(x), ref)


def test_a_run_equals_the_run_through_dm_calls(monkeypatch):
    """``_Context.run`` with the buffers against the same run with buffering switched off (the ordinary path)."""
    problem, opt, dms = _prepared()
    p, lo, starts = _starts(opt, dms, 4, seed=11)
    hi, lbg, ubg = (np.array(dms[k].nonzeros()) for k in ("ubx", "lbg", "ubg"))
    context = optimize._Context(opt, problem, optimize._scales(problem), p, lo, hi, lbg, ubg, 0, 0.0)
    fast = [context.run(x0, opt.sqp_solver()) for x0 in starts]
    monkeypatch.setattr(optimize._Buffered, "applicable", staticmethod(lambda function: False))
    opt._buffers.clear()
    slow = [context.run(x0, opt.sqp_solver()) for x0 in starts]
    for a, b in zip(fast, slow, strict=True):
        assert (a.status, a.message, a.iterations, a.value, a.violation) == (b.status, b.message, b.iterations,
                                                                              b.value, b.violation)
        assert np.array_equal(a.x, b.x) and np.array_equal(a.M, b.M)
        assert np.array_equal(a.lam_x, b.lam_x) and np.array_equal(a.lam_g, b.lam_g)


def test_whole_solves_equal_the_solves_through_dm_calls(monkeypatch):
    problem = flagship_problem(multistart=4, seed=5)
    fast = {m: GraspOptimizer(problem).solve(problem, method=m).to_dict() for m in ("ipopt", "auto", "sqp")}
    monkeypatch.setattr(optimize._Buffered, "applicable", staticmethod(lambda function: False))
    for method, got in fast.items():
        ref = GraspOptimizer(problem).solve(problem, method=method).to_dict()
        for d in (got, ref):
            d.pop("timings"), d.pop("timestamp")
            d["multistart"].pop("solve_times")
        assert got == ref, method


def test_a_failed_buffered_evaluation_repeats_the_ordinary_call():
    """An nlpsol that reports its failure (error_on_fail): the buffered evaluation raises CasADi's RuntimeError
    (or reports a return code != 0, and the run repeats the DM call, which raises it), and that becomes an "error"
    run as before. (The buffer's return code after a raising evaluation is left unset by CasADi: not asserted.)"""
    problem, opt, dms = _prepared()
    p, lo, starts = _starts(opt, dms, 1)
    xv, pv, t, g, _, _ = opt._nlp_parts
    gv = ca.vertcat(*g, *opt._epigraph_rows(optimize._IDENTITY_ORDER))
    strict = ca.nlpsol("strict", "ipopt", {"x": xv, "p": pv, "f": -t, "g": gv},
                       {"error_on_fail": True, "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                        "ipopt.max_iter": 1})
    buffered = opt._buffered(strict)
    hi, lbg, ubg = (np.array(dms[k].nonzeros()) for k in ("ubx", "lbg", "ubg"))
    context = optimize._Context(opt, problem, optimize._scales(problem), p, lo, hi, lbg, ubg, 0, 0.0)
    run = context.run(starts[0], strict)
    assert buffered is not None and opt._buffered(strict) is buffered  # the buffer the run evaluated first
    assert run.status == Status.ERROR and "RuntimeError" in run.message and run.traceback


def test_a_solver_that_is_no_function_is_called_the_ordinary_way():
    _, opt, _ = _prepared()
    assert opt._buffered(lambda **kwargs: None) is None
    sparse = ca.Function("sparse", [ca.SX.sym("x", 2)], [ca.SX(ca.Sparsity.diag(2))])
    assert not optimize._Buffered.applicable(sparse)


def test_an_exception_inside_a_buffered_evaluation_is_the_dm_calls():
    """A Python exception inside the evaluation (a callback's): RuntimeError, as from the DM call."""

    class Interrupt(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.construct("interrupt", {})

        def eval(self, arg):
            raise ValueError("inside")

    callback = Interrupt()
    x = ca.MX.sym("x")
    function = ca.Function("f", [x], [callback(x)])
    with pytest.raises(RuntimeError):
        function(1.0)
    with pytest.raises(RuntimeError):
        optimize._Buffered(function)()


def test_a_signal_inside_a_buffered_evaluation_raises_keyboard_interrupt():
    """Ctrl-C while IPOPT checks for signals: the buffer's evaluation returns with the handler's KeyboardInterrupt
    set, which Python reports as a SystemError whose context is that KeyboardInterrupt (measured with SIGALRM on a
    long IPOPT solve); the DM call reports NonIpopt_Exception_Thrown there, which the run turns into
    KeyboardInterrupt. Other SystemErrors propagate."""
    _, opt, _ = _prepared()
    buffered = optimize._Buffered(opt._aux_M)

    def interrupted():
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise SystemError("returned a result with an exception set") from None

    buffered.evaluate = interrupted
    with pytest.raises(KeyboardInterrupt):
        buffered()

    def broken():
        raise SystemError("something else")

    buffered.evaluate = broken
    with pytest.raises(SystemError):
        buffered()


_finite = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(_finite, _finite, _finite, st.floats(-1.0, 200.0), st.floats(1.0, 200.0),
                          st.floats(1.0, 3000.0), st.floats(1.0, 3000.0), _finite, st.floats(-5.0, -0.01),
                          st.floats(-2.0, 2.0), st.booleans()), min_size=1, max_size=4),
       st.one_of(st.none(), st.tuples(_finite, _finite, _finite, _finite, _finite)))
def test_grasp_sums_in_floats_equal_the_sum_of_the_contact_arrays(rows, load):
    contacts = []
    for px, py, angle, ko, kf, sx, sy, phi, fx, fy, sliding in rows:
        if ko + kf <= 0.0:
            ko = 1.0
        contacts.append(Contact(position=(px * 0.01, py * 0.01), angle=angle, object_curvature=ko,
                                finger_curvature=kf, stiffness=(sx, sy), force=(fx, 0.0 if sliding else fy),
                                stiffness_angle=phi, mode="sliding" if sliding else "rolling", friction=0.5))
    ld = None if load is None else Load(force=load[:2], point=(load[2] * 0.01, load[3] * 0.01), moment=load[4])
    G_ref, H_ref = load_gradient_hessian(ld)
    for c in contacts:
        Gk, Hk = contact_gradient_hessian(c)
        G_ref, H_ref = G_ref + Gk, H_ref + Hk
    G, H = grasp_gradient_hessian(contacts, ld)
    assert np.array_equal(G, G_ref) and np.array_equal(H, H_ref)
    assert np.array_equal(optimize._grasp_gradient(contacts, ld), G_ref)


def test_trig_of_plain_floats_is_maths_and_equals_numpys():
    assert mechanics._trig(0.5, 1, 2.0) == (math.sin, math.cos)
    assert mechanics._trig(np.float64(0.5), 1.0) == (np.sin, np.cos)
    assert mechanics._trig(True, 1.0) == (np.sin, np.cos)
    assert mechanics._trig(ca.SX.sym("a"), 1.0) == (ca.sin, ca.cos)
    values = np.random.default_rng(0).uniform(-20.0, 20.0, 2000)
    assert all(math.sin(v) == np.sin(v) and math.cos(v) == np.cos(v) for v in values.tolist())
    # the float path returns floats, an array path arrays
    G, H = mechanics.contact_terms(0.01, 0.02, 0.3, 10.0, 50.0, 400.0, 300.0, 0.2, -1.0, 0.1)
    assert all(type(g) is float for g in G) and all(type(h) is float for row in H for h in row)


def test_float_terms_give_numpys_inf_where_a_denominator_is_zero():
    """A zero sliding margin: numpy scalar arithmetic gave inf/nan there (and a warning), plain floats would raise
    ZeroDivisionError; the float path falls back to numpy's trigonometry, so the terms are numpy's."""
    args = (0.01, 0.02, 0.3, 10.0, 50.0, 400.0, 400.0, 0.0, 0.0, 0.0)  # s'22 = s_y + 0 = 400: not zero
    zero = (0.01, 0.02, 0.3, 10.0, 50.0, 400.0, 0.0, 0.0, 0.0, 0.0)  # s'22 = 0
    for a in (args, zero):
        with np.errstate(divide="ignore", invalid="ignore"):
            ref = mechanics._contact_terms(*a, sliding=True, trig=(np.sin, np.cos))
            got = mechanics.contact_terms(*a, sliding=True)
        assert np.array_equal(np.array(got[1], dtype=float), np.array(ref[1], dtype=float), equal_nan=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        H = np.array(mechanics.contact_terms(*zero, sliding=True)[1], dtype=float)
    assert not np.isfinite(H).all()
    with pytest.raises(ZeroDivisionError):  # K = kappa_o + kappa_f = 0 raised before as well (plain floats)
        mechanics.contact_terms(0.01, 0.02, 0.3, 10.0, -10.0, 400.0, 300.0, 0.2, -1.0, 0.1)
