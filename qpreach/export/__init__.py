"""Exports of qpreach robots to other tools: OpenSim models (:func:`to_osim`)."""

from .osim import ExportError, joint_groups, marker_frames, to_osim

__all__ = ["ExportError", "joint_groups", "marker_frames", "to_osim"]
