"""Matplotlib set-up shared by every figure: headless backend, one style, PNG output."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plt", "new_figure", "save_figure"]


def new_figure(width_in: float = 7.0, height_in: float = 4.5):
    fig, ax = plt.subplots(figsize=(width_in, height_in), dpi=110)
    ax.grid(True, which="both", alpha=0.3)
    return fig, ax


def save_figure(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path
