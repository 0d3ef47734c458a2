"""Evaluation: fixed suites, the runner, reports and plots."""
