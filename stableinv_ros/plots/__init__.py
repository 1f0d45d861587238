"""Figures like the paper's (matplotlib, Agg backend: files only, no display)."""
import matplotlib

matplotlib.use('Agg')
