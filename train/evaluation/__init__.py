"""Evaluation of controllers: seeded episodes, metrics, bootstrap intervals, paired tests, power, plots."""
