"""Experiment families, one package each."""
