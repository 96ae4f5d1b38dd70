"""Subcommands of ``e2e-course``: one module each, with ``register(subparsers)``.

A module may define ``USER_ERRORS`` (exception classes printed as one-line errors, exit 2).
"""
