"""Shared matplotlib set-up: a headless backend and one way to save a figure."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the headless Agg backend (imported on first use)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    plt.rcParams.update({"figure.dpi": 100, "savefig.dpi": 110, "font.size": 9,
                         "axes.grid": True, "grid.alpha": 0.3})
    return plt


def save(fig: Any, path: Path, tight: bool = True) -> str:
    """Save and close ``fig``; return the file name (for the report's links)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if tight:
        fig.tight_layout()
    fig.savefig(path, metadata={"Software": None})  # no version stamp: same seed, same bytes
    pyplot().close(fig)
    return path.name
