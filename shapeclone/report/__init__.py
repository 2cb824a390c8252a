"""Proof of likeness: compare two populations' DNA and write a self-contained report.

``compare(a, b)`` -> ``Comparison`` (numbers and a verdict); ``write_report(comparison, out_dir, ...)``
-> the report folder's ``index.html`` (figures, tables, config, versions). Core package: knows no
grain; families of shapes add their sections through ``report_sections`` plugins.
"""

from .stats import Comparison, compare

__all__ = ["Comparison", "compare", "write_report"]


def __getattr__(name):  # matplotlib is imported only when a report is written
    if name == "write_report":
        from .html import write_report

        return write_report
    raise AttributeError(name)
