"""The ``fuzzyjax`` command line: argument parsing, the training runner and its config."""

from fuzzyjax.cli.main import main

__all__ = ["main"]
