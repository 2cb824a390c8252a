"""Readers of per-grain tables made by other tools (registered under the entry-point group
``shapeclone.tables``)."""
