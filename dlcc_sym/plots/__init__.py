"""Stage 7, plots: the figures of one evaluated case (`figures`); matplotlib is imported only when a figure is drawn.
"""
