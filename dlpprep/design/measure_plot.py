"""Figure of a measurement sweep, laid out like Walker et al. 2017 Figs. 8 and 9."""

from __future__ import annotations

import numpy as np

from dlpprep.design import gyroid as gy


def plot_rows(rows: list, type_: str, grid: int, path: str) -> None:
    """Three panels: C vs porosity and vs pore/strut ratio (Fig. 8 left), pore and strut vs C
    (Fig. 9), surface area per volume vs porosity (Fig. 8 right); the paper's fits overlaid
    for the gyroid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = np.array([r.level_constant for r in rows])
    n_mesh = np.array([r.porosity_mesh for r in rows])
    pore = np.array([r.pore_um_111 for r in rows])
    strut = np.array([r.strut_um_111 for r in rows])
    pore_s = np.array([r.pore_um_sphere for r in rows])
    strut_s = np.array([r.strut_um_sphere for r in rows])
    sv = np.array([r.surface_area_per_volume_per_mm for r in rows])
    sv_solid = np.array([r.surface_area_per_solid_volume_per_mm for r in rows])
    fig, ax = plt.subplots(1, 3, figsize=(13, 4.0), dpi=90)
    paper = type_ == "gyroid"
    cc = np.linspace(c.min(), c.max(), 200)

    a = ax[0]
    a.plot(n_mesh, c, "o", color="C0", label="porosity n (mesh)")
    xi = pore / strut
    a2 = a.twiny()
    a2.plot(xi, c, "s", color="C1", label="ratio ξ = pore/strut")
    if paper:
        nn = np.linspace(0.02, 0.98, 200)
        a.plot(nn, gy.paper_c_from_porosity(nn), "-", color="C0", lw=1, label="eq. 7")
        xx = np.linspace(xi.min(), min(xi.max(), 8.0), 200)
        a2.plot(xx, gy.paper_c_from_ratio(xx), "-", color="C1", lw=1, label="eq. 8")
    a.set_xlabel("porosity n")
    a2.set_xlabel("pore/strut ratio ξ")
    a.set_ylabel("level constant C")
    a.legend(loc="lower left", fontsize=7)
    a2.legend(loc="upper right", fontsize=7)

    a = ax[1]
    a.plot(c, pore, "o", color="C0", label="pore [111] (grid)")
    a.plot(c, strut, "o", color="C3", label="strut [111] (grid)")
    a.plot(c, pore_s, "^", mfc="none", color="C0", label="pore, inscribed sphere")
    a.plot(c, strut_s, "^", mfc="none", color="C3", label="strut, inscribed sphere")
    if paper:
        a.plot(cc, gy.paper_pore_um_2pi(cc), "-", color="C0", lw=1, label="eq. 9")
        a.plot(cc, gy.paper_strut_um_2pi(cc), "-", color="C3", lw=1, label="eq. 10")
    a.set_xlabel("level constant C")
    a.set_ylabel("size (µm), 1 mm cell")
    a.legend(fontsize=7)

    a = ax[2]
    a.plot(n_mesh, sv, "o-", color="C2", label="S / V cell")
    a.set_xlabel("porosity n")
    a.set_ylabel("surface area per cell volume (1/mm)")
    a3 = a.twinx()
    a3.plot(n_mesh, sv_solid, "s--", color="C4", label="S / V solid")
    a3.set_ylabel("surface area per solid volume (1/mm)")
    a.legend(loc="upper left", fontsize=7)
    a3.legend(loc="upper right", fontsize=7)
    fig.suptitle(f"{type_}: virtual measurements of a 1 mm cell on a {grid}³ grid")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
