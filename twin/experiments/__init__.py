"""Experiments: the lockstep loop (no transport), campaigns, the paper's outcomes, reports,
claims, figures, results files, and the beyond-the-paper page (beyond/)."""
