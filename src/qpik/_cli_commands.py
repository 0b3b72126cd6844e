"""Subcommands of the ``qpik`` CLI (registered with :func:`qpik.cli.command`)."""

from __future__ import annotations
