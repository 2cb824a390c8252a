"""Grain sections of the likeness report, registered as ``shapeclone.report_sections`` plugins.

``gradation`` (sieve curves, D10/D30/D60/Cu/Cc with their noise bands) and ``thesis_tables``
(our errors beside the published GSC 2.0 figures); ``mechanics`` gives the triaxial test's
title and metric labels to the core's generic mechanics section.
"""
