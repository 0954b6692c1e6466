"""Stiffness-mode figures: :func:`plot_modes` (the rigid motion of each eigenvector of ``D H D``) and
:func:`plot_energy_landscape` (the energy reference against the quadratic model along each mode).

Part of :mod:`graspopt.plot`, which re-exports the public names; the conventions are stated there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Polygon
from matplotlib.ticker import MaxNLocator

from .model import GraspInputError
from .plot_scene import (
    _REQUIRED,
    _axes_unit,
    _Extent,
    _figure_and_axes,
    _grasp_data,
    _number,
    _outline_pieces,
    _repeated_groups,
    _repeated_note,
    _root_figure,
    _rot,
    _scaled_eigen,
    _scene_size,
    _shown_eigenvalues,
)
from .style import (
    OKABE_ITO,
    SERIES_COLOURS,
    SERIES_LINESTYLES,
    SERIES_MARKERS,
    format_length,
    set_length_axes,
    styled,
)

# ----------------------------------------------------------------------------------------------------------
# plot_modes
# ----------------------------------------------------------------------------------------------------------


def mode_displacement(eigenvector, characteristic_length: float, amplitude: float) -> np.ndarray:
    """``eps = a D v = a (v_x, v_y, v_zeta / L_c)`` (m, m, rad) of an eigenvector v of ``D H D``.

    ``eps^T H eps = a^2 v^T D H D v``, so a unit v displaced by a (m) stores ``a^2 lambda / 2`` (J).
    """
    v = np.asarray(eigenvector, dtype=float).reshape(3)
    return amplitude * np.array([v[0], v[1], v[2] / characteristic_length])


def _rigid_motion(points: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """``Rot(zeta) q + (x, y)`` for object points q (2, n)."""
    return _rot(eps[2]) @ points + eps[:2, None]


@styled
def plot_modes(grasp, eigenvalues=None, eigenvectors=None, *, load=_REQUIRED,
               characteristic_length: float | None = None, shape=None, amplitude: float | None = None,
               axes=None, units: str = "auto", modes: Sequence[int] | None = None) -> Figure:
    """The object displaced along each eigenvector of the scaled stiffness matrix (as Figures 4 and 8).

    The eigenvector v (a column of ``eigenvectors``) of ``D H D``, ``D = diag(1, 1, 1/L_c)``, is the object
    displacement ``eps = a D v = a (v_x, v_y, v_zeta / L_c)`` (m, m, rad); each panel shows the outline
    ``Rot(a v_zeta / L_c) q + a (v_x, v_y)`` (solid, gid ``outline-displaced-j``) over the original outline
    (dashed, gid ``outline-original-j``), the displaced contact points, and the centre of the finite rotation
    (gid ``rotation-centre``) when the mode turns the object. Titles give the eigenvalues in N/m (a zero
    eigenvalue as 0); repeated eigenvalues are said on the figure (gid ``repeated-note``), since their modes
    are then one arbitrary basis of the eigenspace.

    Args:
        grasp: a result-like object (its contacts, load, shape, L_c and eigen-decomposition are drawn), or bare
            contacts, which then need ``load=``.
        eigenvalues: (m,) eigenvalues of ``D H D`` (N/m). With ``eigenvectors``; default the result's, else
            computed from the closed-form H (eq. (12), load included) with ``numpy.linalg.eigh``.
        eigenvectors: (3, m) eigenvectors as columns.
        load: the external :class:`Load` (None: none); default the result's; required for bare contacts.
        characteristic_length: L_c (m); default the result's or shape's (see :func:`_grasp_data`).
        shape: outline source (``outline(n)``); without one, local arcs at the contacts are displaced.
        amplitude: a (m), the drawn displacement scale; default 0.15 L_c (exaggerated so the motion shows).
        axes: a sequence of m axes to draw into; a new figure with one panel per mode when None (only then a
            figure title and legend are added).
        units: "auto", "m" or "mm" for the tick labels (data in m).
        modes: indices of the modes to draw (default all); zero and repeated eigenvalues are still judged
            against the whole spectrum.

    Returns:
        The figure.
    """
    data = _grasp_data(grasp, shape=shape, load=load, characteristic_length=characteristic_length,
                       eigenvalues=eigenvalues, eigenvectors=eigenvectors)
    all_values, all_vectors = _scaled_eigen(data)
    if modes is None:
        modes = list(range(all_values.size))
    else:
        modes = list(modes)
        if not modes or not all(isinstance(i, (int, np.integer)) and 0 <= i < all_values.size for i in modes):
            raise GraspInputError("modes", modes, f"expected mode indices in 0..{all_values.size - 1}")
    values, vectors = all_values[modes], all_vectors[:, modes]
    L = data.characteristic_length
    a = 0.15 * L if amplitude is None else float(amplitude)
    if not (math.isfinite(a) and a > 0):
        raise GraspInputError("amplitude", amplitude, "must be a finite length > 0 (m)")
    m = values.size
    own_figure = axes is None
    if own_figure:
        fig = Figure(figsize=(2.6 * m + 0.4, 3.4), layout="constrained")
        axes = [fig.add_subplot(1, m, i + 1) for i in range(m)]
    else:
        axes = list(axes)
        if len(axes) != m or not all(isinstance(x, Axes) for x in axes):
            raise GraspInputError("axes", axes, f"expected {m} matplotlib Axes, one per mode")
        fig = _root_figure(axes[0])
    size = _scene_size(data)
    unit = _axes_unit(units, size)
    pieces, closed = _outline_pieces(data, size)
    positions = np.array([c.position for c in data.contacts]).T
    shown = _shown_eigenvalues(all_values)[modes]
    repeated_all = {i for group in _repeated_groups(all_values) for i in group}
    repeated = {j for j, i in enumerate(modes) if i in repeated_all}
    extent = _Extent()
    moved_all = []
    for i in range(m):
        eps = mode_displacement(vectors[:, i], L, a)
        moved_all.append([_rigid_motion(piece, eps) for piece in pieces])
        for piece in pieces + moved_all[-1]:
            extent.add(piece)
    for i, ax in enumerate(axes):
        colour = SERIES_COLOURS[i % len(SERIES_COLOURS)]
        eps = mode_displacement(vectors[:, i], L, a)
        for j, (piece, moved) in enumerate(zip(pieces, moved_all[i], strict=True)):
            (orig,) = ax.plot(piece[0], piece[1], color="0.45", lw=1.0, ls="--", zorder=1)
            orig.set_gid(f"outline-original-{j}")
            if closed:
                fill = Polygon(moved.T, closed=True, facecolor=colour, alpha=0.12, edgecolor="none", zorder=0)
                ax.add_patch(fill)
            (disp,) = ax.plot(moved[0], moved[1], color=colour, lw=1.6, zorder=2)
            disp.set_gid(f"outline-displaced-{j}")
        ax.plot(positions[0], positions[1], ls="none", marker="o", ms=3.5, color="0.45", zorder=3)
        moved_contacts = _rigid_motion(positions, eps)
        (mc,) = ax.plot(moved_contacts[0], moved_contacts[1], ls="none", marker="o", ms=3.5, color=colour,
                        zorder=4)
        mc.set_gid("contacts-displaced")
        ax.plot([0.0], [0.0], marker="+", color="0.45", ms=8, ls="none", zorder=3)
        (mo,) = ax.plot([eps[0]], [eps[1]], marker="+", color=colour, ms=8, ls="none", zorder=4)
        mo.set_gid("origin-displaced")
        if abs(eps[2]) > 1e-12:
            centre = np.linalg.solve(np.eye(2) - _rot(eps[2]), eps[:2])  # fixed point of the rigid motion
            if np.linalg.norm(centre) <= 1.5 * size:  # farther away it is nearly a translation
                (rc,) = ax.plot([centre[0]], [centre[1]], marker="x", ms=7, mew=1.8, ls="none",
                                color=OKABE_ITO["vermillion"], zorder=5)
                rc.set_gid("rotation-centre")
                extent.add(centre)
        v = np.round(vectors[:, i], 2) + 0.0  # no "-0.00"
        mark = "" if i not in repeated else " (repeated)" if own_figure else " (repeated:\nany basis of its eigenspace)"
        ax.set_title(f"$\\lambda_{modes[i] + 1}$ = {_number(shown[i])} N/m{mark}\n"
                     f"v = ({v[0]:.2f}, {v[1]:.2f}, {v[2]:.2f})", fontsize=7.5)
    for ax in axes:
        extent.apply(ax)
        set_length_axes(ax, unit)
        ax.xaxis.set_major_locator(MaxNLocator(3 if len(axes) > 2 else 4))
        ax.yaxis.set_major_locator(MaxNLocator(5))
    note = _repeated_note(all_values) if repeated else ""
    if own_figure:
        handles = [Line2D([], [], color="0.45", ls="--", lw=1.0, label="initial"),
                   Line2D([], [], color=SERIES_COLOURS[0], lw=1.6, label="displaced"),
                   Line2D([], [], marker="x", mew=1.8, ls="none", color=OKABE_ITO["vermillion"],
                          label="centre of rotation")]
        fig.suptitle(f"eigenvectors v of $DHD$ as displacements $\\varepsilon = a\\,(v_x, v_y, v_\\zeta/L_c)$\n"
                     f"a = {format_length(a, unit, 3)} {unit}, $L_c$ = {format_length(L, unit, 3)} {unit}")
        legend = fig.legend(handles=handles, loc="outside lower center", ncols=3, title=note or None)
        if note:  # the legend's title: laid out with it, below the panels
            legend.get_title().set(color=OKABE_ITO["vermillion"], fontsize=7.5, gid="repeated-note")
    return fig


# ----------------------------------------------------------------------------------------------------------
# plot_energy_landscape
# ----------------------------------------------------------------------------------------------------------


def _energy_unit(magnitude: float) -> tuple[str, float]:
    if magnitude >= 1.0:
        return "J", 1.0
    if magnitude >= 1e-3:
        return "mJ", 1e3
    return r"$\mu$J", 1e6


def energy_along_mode(contacts, load, eigenvector, characteristic_length: float, amplitudes):
    """Exact energy change ``U(a D v) - U(0)`` (J) along an eigen-direction, from the energy reference.

    Evaluated from a = 0 outwards on each side; a sliding contact that loses its local energy minimum
    (:func:`graspopt.energy.grasp_energy` raises ArithmeticError, eq. (20)) ends that side.

    Returns:
        ``(a, dU, a_failed)``: the amplitudes that could be evaluated (ascending, contiguous about 0, m),
        the energies (J), and the amplitudes (m) where evaluation first failed on each side (may be empty).
    """
    from .energy import grasp_energy

    amplitudes = np.sort(np.asarray(amplitudes, dtype=float).reshape(-1))
    U0 = grasp_energy(contacts, np.zeros(3), load)
    failed = []
    sides = []
    for side in (amplitudes[amplitudes >= 0], amplitudes[amplitudes < 0][::-1]):
        good_a, good_u = [], []
        for a in side:
            try:
                U = grasp_energy(contacts, mode_displacement(eigenvector, characteristic_length, a), load)
            except ArithmeticError:
                failed.append(float(a))
                break
            good_a.append(a)
            good_u.append(U - U0)
        sides.append((good_a, good_u))
    (pa, pu), (na, nu) = sides
    a = np.array(na[::-1] + pa, dtype=float)
    dU = np.array(nu[::-1] + pu, dtype=float)
    return a, dU, failed


@styled
def plot_energy_landscape(contacts, load=_REQUIRED, eigenvalues=None, eigenvectors=None, *,
                          characteristic_length: float | None = None, amplitudes=None,
                          ax: Axes | None = None, units: str = "auto") -> Figure:
    """Exact potential energy along each eigen-direction against the quadratic model of G and H.

    Along ``eps(a) = a D v`` (v an eigenvector of ``D H D``; a in m, the rotation scaled by L_c) the figure
    shows the exact ``U(eps) - U(0)`` of the energy reference (solid, gid ``energy-mode-i``;
    :func:`graspopt.energy.grasp_energy`, eqs. (8), (11)) and the second-order model
    ``G . eps + 1/2 eps^T H eps`` (dashed, gid ``quadratic-mode-i``; G, H from
    :func:`graspopt.mechanics.grasp_gradient_hessian`, eq. (12)), which in equilibrium (G = 0) equals
    ``a^2 lambda / 2``. Where they part, the linear stability analysis stops describing the grasp. A curve
    ends (marker ``x``) where a sliding contact loses its energy minimum. Energies in J, mJ or microjoule as
    the y label says. The exact curves are solid, the quadratic ones dashed with open markers, one colour and
    one legend entry per mode.

    Args:
        contacts: a result-like object (contacts, load, L_c, eigen-decomposition taken from it), or bare
            contacts, which then need ``load`` (None: no load).
        load: the external :class:`Load`; default the result's.
        eigenvalues, eigenvectors: of ``D H D`` (N/m; vectors as columns). Default the result's, else
            computed from the closed-form H.
        characteristic_length: L_c (m).
        amplitudes: the amplitudes a (m) to evaluate; default 41 values in [-0.5 L_c, 0.5 L_c].
        ax: axes to draw into.
        units: "auto", "m" or "mm": the unit of the amplitude axis (data in m).

    Returns:
        The figure.
    """
    from .mechanics import grasp_gradient_hessian

    data = _grasp_data(contacts, load=load, characteristic_length=characteristic_length,
                       eigenvalues=eigenvalues, eigenvectors=eigenvectors)
    values, vectors = _scaled_eigen(data)
    L = data.characteristic_length
    if amplitudes is None:
        amplitudes = np.linspace(-0.5 * L, 0.5 * L, 41)
    amplitudes = np.sort(np.asarray(amplitudes, dtype=float).reshape(-1))
    if amplitudes.size < 2 or not np.all(np.isfinite(amplitudes)):
        raise GraspInputError("amplitudes", amplitudes, "expected at least two finite amplitudes (m)")
    G, H = grasp_gradient_hessian(data.contacts, data.load)
    own_figure = ax is None
    lunit = _axes_unit(units, _scene_size(data))
    shown = _shown_eigenvalues(values)

    curves = []
    for i in range(values.size):
        v = vectors[:, i]
        a_exact, dU, failed = energy_along_mode(data.contacts, data.load, v, L, amplitudes)
        eps = np.array([mode_displacement(v, L, a) for a in amplitudes])
        quadratic = eps @ G + 0.5 * np.einsum("ni,ij,nj->n", eps, H, eps)
        curves.append((a_exact, dU, failed, quadratic))
    magnitude = max([float(np.max(np.abs(c[3]))) for c in curves]
                    + [float(np.max(np.abs(c[1]))) for c in curves if c[1].size])
    unit, factor = _energy_unit(magnitude)

    m = values.size
    repeated = {i for group in _repeated_groups(values) for i in group}
    if own_figure:  # one panel per mode: curves of equal eigenvalues would hide one another on one axes
        fig = Figure(figsize=(2.3 * m + 0.9, 3.3), layout="constrained")
        panels = list(fig.subplots(1, m, sharey=True, squeeze=False)[0])
    else:
        fig, ax = _figure_and_axes(ax, None)
        panels = [ax] * m
    handles = []
    any_failed = False
    for i, (a_exact, dU, failed, quadratic) in enumerate(curves):
        target = panels[i]
        colour = SERIES_COLOURS[i % len(SERIES_COLOURS)]
        mark = " (repeated)" if i in repeated else ""
        label = f"mode {i + 1}: $\\lambda$ = {_number(shown[i])} N/m{mark}"
        (exact,) = target.plot(a_exact, dU * factor, color=colour, lw=1.8, ls=SERIES_LINESTYLES[0], label=label)
        exact.set_gid(f"energy-mode-{i}")
        handles.append(exact)
        (quad,) = target.plot(amplitudes, quadratic * factor, color=colour, lw=1.1, ls=(0, (4, 2)), zorder=3,
                              marker=SERIES_MARKERS[i % len(SERIES_MARKERS)], ms=3.5, mfc="white",
                              markevery=max(1, amplitudes.size // 10))
        quad.set_gid(f"quadratic-mode-{i}")
        if failed and a_exact.size:
            ends = [a_exact[0]] if any(f < 0 for f in failed) else []
            ends += [a_exact[-1]] if any(f >= 0 for f in failed) else []
            ends_u = [float(dU[0]) if e == a_exact[0] else float(dU[-1]) for e in ends]
            (stop,) = target.plot(ends, np.array(ends_u) * factor, ls="none", marker="x", ms=9, mew=2,
                                  color=colour)
            stop.set_gid(f"energy-end-{i}")
            any_failed = True
        if own_figure:
            target.set_title(label, fontsize=8)
    style = [Line2D([], [], color="0.3", lw=1.8, label="exact energy (energy reference)"),
             Line2D([], [], color="0.3", lw=1.1, ls=(0, (4, 2)), marker="o", ms=3.5, mfc="white",
                    label=r"quadratic model $G\cdot\varepsilon + \frac{1}{2}\varepsilon^T H \varepsilon$")]
    if any_failed:
        style.append(Line2D([], [], color="0.3", ls="none", marker="x", ms=9, mew=2,
                            label="a sliding contact loses its energy minimum beyond"))
    for target in dict.fromkeys(panels):
        target.axhline(0.0, color="0.6", lw=0.8, zorder=0)
        set_length_axes(target, lunit, x="amplitude $a$", y=None)
        target.xaxis.set_major_locator(MaxNLocator(5))
        target.set_ylim(bottom=min(target.get_ylim()[0], -0.05 * magnitude * factor))
    panels[0].set_ylabel(f"$U(\\varepsilon) - U(0)$ ({unit})")
    definition = (f"$\\varepsilon = a\\,(v_x, v_y, v_\\zeta / L_c)$ along eigenvectors v of $DHD$, $L_c$ = "
                  f"{format_length(L, lunit, 3)} {lunit}")
    if own_figure:
        fig.suptitle(definition)
        fig.legend(handles=style, loc="outside lower center", ncols=len(style))
    else:
        panels[0].set_xlabel(f"amplitude $a$ ({lunit}),  " + definition.split(" along")[0] + f",  $L_c$ = "
                             f"{format_length(L, lunit, 3)} {lunit}")
        panels[0].legend(handles=handles + style, fontsize=6.5, loc="best")
    return fig


