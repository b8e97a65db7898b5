"""Plots and videos: figures drawn from the data they are given, and clips of a task (no experiment logic)."""
