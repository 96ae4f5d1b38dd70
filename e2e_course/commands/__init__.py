"""Subcommands of ``e2e-course``: one module each, listed in ``e2e_course.cli.COMMANDS``.

A module has ``add_arguments(parser)`` and ``run(args)``; it imports torch, highway-env and the
heavier parts of the package inside ``run``, so that ``--help`` stays fast.
"""
