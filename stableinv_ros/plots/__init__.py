"""Figures like the paper's (matplotlib, Agg backend: files only, no display)."""
import matplotlib

matplotlib.use('Agg')


def save_figure(fig, path, dpi=120):
    """tight_layout, write ``path`` (creating its folder), close; returns the path."""
    from pathlib import Path

    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
