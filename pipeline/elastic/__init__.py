"""Elastic shape analysis of curves in R^d (SRV framework); imports nothing from the rest of the package."""
