"""The pure metrology core: arrays in, results out; no I/O, no settings, no globals.

Nothing in this package imports ``sheetgauge.api``, ``store``, ``jobs`` or ``devices``.
"""
