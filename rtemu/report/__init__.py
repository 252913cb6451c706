"""Outputs of a run: the run-directory writers, summary tables, plots and trace export.

Submodules are imported explicitly (``rtemu.report.rundir``, ``rtemu.report.tables``).
"""
