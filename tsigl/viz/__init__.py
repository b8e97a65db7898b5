"""Plots, videos and the report."""
