"""Layer 1, the model: loading MJCF robots, their metadata, shipped resources, frames.

Imports nothing from the layers above (:mod:`qpik.ik`, :mod:`qpik.experiment`).
"""
