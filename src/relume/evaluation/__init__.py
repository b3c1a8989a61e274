"""Evaluation (section 5's validation): trials and sweeps, baselines, figures and report, synthetic data."""
