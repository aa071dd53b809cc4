"""The final report, generated from files (``marsnav report``)."""

from marsnav.report.build import build_report, ros_graph_mermaid

__all__ = ["build_report", "ros_graph_mermaid"]
