"""How the reports' figures look: one resolution and one matplotlib style (``rc_context``) for
the study's figures and the validation report's Fig. 8."""

DPI = 150
STYLE = {
    "font.size": 11, "axes.titlesize": 12, "axes.labelsize": 11, "xtick.labelsize": 10,
    "ytick.labelsize": 10, "legend.fontsize": 9.5, "axes.spines.top": False, "axes.spines.right": False,
    "hatch.linewidth": 0.8, "savefig.facecolor": "white",
}
