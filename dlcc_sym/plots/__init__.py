"""Stage 7, plots: the figures of one evaluated case (`figures`, `motion`), what they share (`style`), and the worker
processes that draw many at once (`workers`); matplotlib is imported only when a figure is drawn.
"""
