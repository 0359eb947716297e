"""How the reports' figures look: one resolution and one matplotlib style (``rc_context``) for
the study's figures and the validation report's Fig. 8. No text under 11 pt: the widest figures
(15 in) show at about half size in the HTML report, and 11 pt stays above 11 px there
(rlbam.reporting.legibility checks every figure)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # matplotlib is imported by the figures that use the style, not here
    from matplotlib.typing import RcKeyType

DPI = 150
STYLE: dict[RcKeyType, Any] = {
    "font.size": 11, "axes.titlesize": 12, "axes.labelsize": 11, "xtick.labelsize": 11,
    "ytick.labelsize": 11, "legend.fontsize": 11, "axes.spines.top": False, "axes.spines.right": False,
    "hatch.linewidth": 0.8, "savefig.facecolor": "white",
}
