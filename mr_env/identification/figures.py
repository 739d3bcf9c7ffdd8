"""The paper's Figs. 2-5: MR damper characteristics, force vs displacement and force vs velocity per current.

One figure per maximum piston velocity (the paper's 0.052, 0.131, 0.262, 0.524 m/s are Figs. 2, 3, 4, 5),
one loop per constant current, coloured by current. matplotlib is imported only when plotting
(``pip install 'mrdamper-gym[plot]'``); no pyplot state is touched, so it is safe inside other programs.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mr_env.identification.data import DamperTest
from mr_env.signals.excitation import PAPER_MAX_VELOCITIES


def _matplotlib():
    try:
        import matplotlib
        from matplotlib.figure import Figure
    except ModuleNotFoundError:
        raise ModuleNotFoundError(
            "plotting needs matplotlib: pip install 'mrdamper-gym[plot]' (or pip install matplotlib)"
        ) from None
    return matplotlib, Figure


def _velocity(test: DamperTest) -> float:
    """The test's maximum piston velocity label (m/s): metadata if recorded, else max |v| to 1 mm/s."""
    v = test.meta.get("max_velocity")
    return float(v) if isinstance(v, (int, float)) else round(float(np.max(np.abs(test.v))), 3)


def _last_cycle(test: DamperTest) -> slice:
    """The last full excitation cycle when the frequency is known (steady state, one clean loop)."""
    f = test.meta.get("frequency")
    if isinstance(f, (int, float)) and f > 0 and test.duration >= 1.0 / f:
        n = int(round(1.0 / (f * test.ts)))
        return slice(len(test) - n - 1, None)
    return slice(None)


def plot_characteristics(tests: Sequence[DamperTest], out_dir: str | Path, dpi: int = 120) -> list[Path]:
    """Plot Figs. 2-5 from the constant-current tests among ``tests``; return the PNG paths written.

    Tests are grouped by maximum velocity (``meta["max_velocity"]``, else max |v|); tests whose current
    varies are skipped. Each figure shows force (kN) vs displacement (mm) and vs velocity (m/s) over
    the last full cycle of each test, coloured by its current (A).
    """
    matplotlib, Figure = _matplotlib()
    groups: dict[float, list[DamperTest]] = {}
    for t in tests:
        if np.ptp(t.current) <= 1e-9:
            groups.setdefault(_velocity(t), []).append(t)
    if not groups:
        raise ValueError("plot_characteristics: no constant-current tests to plot")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cmap = matplotlib.colormaps["viridis"]
    norm = matplotlib.colors.Normalize(0.0, max(float(t.current[0]) for g in groups.values() for t in g) or 1.0)
    paths = []
    for v in sorted(groups):
        paper = [i for i, p in enumerate(PAPER_MAX_VELOCITIES) if abs(p - v) < 5e-4]
        number = paper[0] + 2 if paper else None
        fig = Figure(figsize=(10, 4.2), layout="constrained")
        ax_x, ax_v = fig.subplots(1, 2, sharey=True)
        for t in sorted(groups[v], key=lambda t: t.current[0]):
            sl, color = _last_cycle(t), cmap(norm(float(t.current[0])))
            ax_x.plot(t.x[sl] * 1e3, t.force[sl] * 1e-3, color=color, lw=1.0)
            ax_v.plot(t.v[sl], t.force[sl] * 1e-3, color=color, lw=1.0)
        ax_x.set(xlabel="displacement (mm)", ylabel="damping force (kN)", title="force vs displacement")
        ax_v.set(xlabel="velocity (m/s)", title="force vs velocity")
        for ax in (ax_x, ax_v):
            ax.grid(True, alpha=0.3)
            ax.axhline(0.0, color="0.5", lw=0.5)
        fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=[ax_x, ax_v], label="current (A)")
        label = f"Fig. {number}. " if number else ""
        fig.suptitle(f"{label}MR damper characteristics at a maximum piston velocity of {v:g} m/s")
        path = out / (f"fig{number}_characteristics_v{v:g}.png" if number else f"characteristics_v{v:g}.png")
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths
