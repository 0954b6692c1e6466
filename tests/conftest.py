"""Shared test configuration and hypothesis strategies for random grasps."""

from __future__ import annotations

import math
import os

import matplotlib
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

matplotlib.use("Agg")

settings.register_profile(
    "default", deadline=None, suppress_health_check=[HealthCheck.too_slow], print_blob=True
)
# CI (.ci/run sets GRASPOPT_HYPOTHESIS_PROFILE=ci): the same pseudo-random examples every run, so that a run's verdict
# does not depend on the draw; a developer's run explores new examples each time (and keeps failures in its database)
settings.register_profile("ci", parent=settings.get_profile("default"), derandomize=True)
settings.load_profile(os.environ.get("GRASPOPT_HYPOTHESIS_PROFILE", "default"))


def curvature_pairs():
    """(kappa_o, kappa_f) in 1/m with K = kappa_o + kappa_f > 0, covering negative, zero and positive values."""
    value = st.one_of(
        st.just(0.0),
        st.floats(-40.0, -0.5),
        st.floats(0.5, 120.0),
    )
    return st.tuples(value, value).filter(lambda k: k[0] + k[1] > 0.5)


@st.composite
def contacts(draw, mode=None):
    """A random valid :class:`graspopt.Contact` (tilted stiffness frames, both curvature signs)."""
    from graspopt import Contact

    mode = draw(st.sampled_from(["rolling", "sliding"])) if mode is None else mode
    kappa_o, kappa_f = draw(curvature_pairs())
    position = (draw(st.floats(-0.1, 0.1)), draw(st.floats(-0.1, 0.1)))
    angle = draw(st.floats(-math.pi, math.pi))
    stiffness = (draw(st.floats(50.0, 5000.0)), draw(st.floats(50.0, 5000.0)))
    phi = draw(st.one_of(st.just(math.pi), st.floats(-math.pi, math.pi)))
    fx = draw(st.floats(-20.0, -0.05))
    fy = 0.0 if mode == "sliding" else draw(st.floats(-10.0, 10.0))
    return Contact(position=position, angle=angle, object_curvature=kappa_o, finger_curvature=kappa_f,
                   stiffness=stiffness, stiffness_angle=phi, force=(fx, fy), mode=mode)
