"""Layer 2, differential IK: tasks, limits, the QP layer, backends and the controller.

Imports from :mod:`qpik.model` only, never from :mod:`qpik.experiment` or the CLI.
"""
