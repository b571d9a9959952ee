"""alfredfc: build, inspect and train on ALFRED-fc, the fetch-and-carry benchmark made from ALFRED."""

__version__ = "0.1.0"
