"""Matplotlib figures drawn off-screen, without pyplot: no process-wide backend switch (``matplotlib.use``),
no global figure list to close. Used by the plots of compare, the checks and the study."""


def subplots(*args, figsize=None, dpi=None, **kwargs):
    """Like ``pyplot.subplots``: (figure, axes) on an Agg canvas; ``figure.savefig`` writes it."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(figure)
    return figure, figure.subplots(*args, **kwargs)
