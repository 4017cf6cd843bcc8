"""Figures of simulation results (matplotlib, Agg canvas, no pyplot)."""
