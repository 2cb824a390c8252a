"""The gradation figure (thesis Fig. 12), built without pyplot's global state."""

from __future__ import annotations

from typing import Any

from matplotlib.figure import Figure

from shapeclone.report.figures import COLORS, axis_label, set_margins

from .gradation import PERCENTS, Gradation

GRADATION_SIZE = (6.4, 4.4)


def gradation_figure(
    curves: tuple[Gradation, Gradation], labels: tuple[str, str], unit: str, errors_pct: dict[str, Any]
) -> Figure:
    """Percentage passing against log diameter with D10/D30/D60 marked, a and b overlaid."""
    fig = Figure(figsize=GRADATION_SIZE)
    ax = fig.add_subplot()
    set_margins(fig, left=0.7, right=0.15, bottom=0.55, top=0.3)
    for gr, label, color in zip(curves, labels, COLORS):
        ax.step(gr.diameters, gr.percent_passing, where="post", color=color, label=f"{label}: Cu={gr.cu:.3f}, Cc={gr.cc:.3f}")
        for p in PERCENTS:
            ax.plot([gr.d[f"D{int(p)}"]], [p], "o", color=color, ms=4)
    for p in PERCENTS:
        ax.axhline(p, color="0.7", lw=0.6, ls=":")
    column = curves[0].column
    ax.set_xscale("log")
    ax.set_ylim(0, 100)
    ax.set_xlabel(axis_label(column, unit) + " (log scale)")
    ax.set_ylabel(f"percentage passing by {curves[0].weighting} [%]")
    ax.set_title(
        f"gradation of {column.replace('_', ' ')}: Cu error {errors_pct['Cu']:+.2f} %, Cc error {errors_pct['Cc']:+.2f} %",
        fontsize=9,
    )
    ax.legend(fontsize=8, loc="lower right")
    return fig
