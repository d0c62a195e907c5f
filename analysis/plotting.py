"""What every figure module does last: lay out, write the PNG, free the figure."""

from __future__ import annotations

from pathlib import Path


def save_figure(fig, path, dpi: int = 120) -> Path:
    """Tight layout, write ``fig`` to ``path`` (folders created), close it
    (pyplot keeps every open figure alive otherwise); returns the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
