"""The report's bar chart: success rates measured here beside the rates published for
EB-Manipulation (reported there, not measured here; a different benchmark and simulator)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from alphaspace.plot import save_figure

# Success on 24 EB-Manipulation episodes (12 pick-and-place + 12 stack), as the AlphaSpace paper reports.
PUBLISHED = {"AlphaSpace 1.5B": 66.67, "GPT-4o": 37.5, "Claude 3.5 Sonnet": 29.17}


def success_chart(measured: Sequence[tuple[str, float]], path: Path, title: str = "Success rate") -> Path:
    """Bars for ``measured`` (label, percent) and, hatched, the published EB-Manipulation numbers."""
    labels = [label for label, _ in measured] + [f"{name}\n(reported)" for name in PUBLISHED]
    values = [value for _, value in measured] + list(PUBLISHED.values())
    colors = ["#2f6db3"] * len(measured) + ["#bbbbbb"] * len(PUBLISHED)
    figure, ax = plt.subplots(figsize=(max(6.0, 1.25 * len(labels)), 4.2))
    bars = ax.bar(range(len(labels)), values, color=colors, edgecolor="black", linewidth=0.6)
    for bar in bars[len(measured) :]:
        bar.set_hatch("//")
    for bar, value in zip(bars, values, strict=True):
        ax.text(bar.get_x() + bar.get_width() / 2, value + 1, f"{value:.1f}%", ha="center", fontsize=8)
    ax.set_xticks(range(len(labels)), labels, fontsize=7)
    ax.set_ylim(0, 110)
    ax.set_ylabel("success (%)")
    ax.set_title(title, fontsize=9)
    ax.text(
        0.99,
        0.97,
        "blue: measured here by our judges (MuJoCo physics or the kinematic checker)\n"
        "grey: published on EB-Manipulation (not measured here)",
        transform=ax.transAxes,
        ha="right",
        va="top",
        fontsize=7,
    )
    return save_figure(figure, path)
