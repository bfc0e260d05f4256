"""Evaluation: predictability model, closed-loop tracking rollouts, metrics and reports."""
