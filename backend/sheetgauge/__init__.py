"""SheetGauge: backlit sheet-metal part metrology."""

__version__ = "0.1.0"
