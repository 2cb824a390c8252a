"""Proof of likeness: compare two populations' DNA and write a self-contained report.

``compare(a, b)`` -> ``Comparison`` (numbers); ``write_report(comparison, out_dir, ...)`` -> the
report folder's ``index.html`` (figures, tables, config, versions). Core package: knows no grain.
"""
from .gradation import Gradation, gradation
from .stats import Comparison, compare

__all__ = ["Comparison", "Gradation", "compare", "gradation", "write_report"]


def __getattr__(name):  # matplotlib is imported only when a report is written
    if name == "write_report":
        from .html import write_report

        return write_report
    raise AttributeError(name)
