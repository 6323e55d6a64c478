"""Figures. Each function takes results (and optionally an axes) and returns the figure;
nothing here computes physics."""
