"""Data sets shipped with qpreach (each folder holds its licence and provenance in a README)."""

__all__: list[str] = []
