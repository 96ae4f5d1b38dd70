"""Which matplotlib backend draws the course's figures: the notebook's inline one in Jupyter,
Agg (PNG files, no screen) on the command line. Every package that draws imports ``pyplot`` from here."""
from __future__ import annotations


def in_notebook() -> bool:
    """True inside IPython or Jupyter."""
    try:
        from IPython import get_ipython
        return get_ipython() is not None
    except ImportError:
        return False


def pyplot():
    """``matplotlib.pyplot``, switched to Agg outside a notebook (a command-line run never needs a screen)."""
    import matplotlib
    if matplotlib.get_backend().lower() != "agg" and not in_notebook():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt
