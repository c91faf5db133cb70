"""Evaluation: the paper's two-stage protocol, baseline controllers, tables and figures."""
