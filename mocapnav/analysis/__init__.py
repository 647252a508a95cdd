"""Measuring flights: the thesis experiments, their metrics against ground truth, plots."""
