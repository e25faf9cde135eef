"""Subcommands of the ``swimenv`` CLI (see :mod:`swimenv.cli`)."""
