"""Subcommands of ``rotri-exec`` (one module each: ``add_parser`` and ``run``)."""
