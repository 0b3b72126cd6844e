"""Layer 3, experiments: specs (schema, reader, checks against a model), targets, building
tasks and limits from a spec, plants, the control loop, reports and media.

Imports from :mod:`qpik.model` and :mod:`qpik.ik`, never from the CLI.
"""
