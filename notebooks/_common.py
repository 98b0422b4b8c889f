"""Shared by the notebooks: their size (full, or the reduced size the test suite runs) and where figures go."""

import os
from pathlib import Path

SMALL = os.environ.get("JTETHER_NOTEBOOK_SIZE", "full") == "small"
FIGURES = Path(os.environ["JTETHER_NOTEBOOK_FIGURES"]) if os.environ.get("JTETHER_NOTEBOOK_FIGURES") else None


def show(fig, name):
    """Display `fig` (inline in Jupyter) and, when JTETHER_NOTEBOOK_FIGURES is set, save it there as name.png."""
    import matplotlib.pyplot as plt

    if FIGURES is not None:
        FIGURES.mkdir(parents=True, exist_ok=True)
        fig.savefig(FIGURES / f"{name}.png", dpi=90)
    plt.show()
    plt.close(fig)
