"""Flight reports from a run folder's files (``beesight report RUN_DIR``)."""

from beesight.companion.report.page import REPORT_FILE, write_report

__all__ = ["REPORT_FILE", "write_report"]
