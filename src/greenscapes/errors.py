"""Exception tree of greenscapes.

Every error a user can cause derives from :class:`GreenscapesError`; the CLI turns one into a
single line on stderr and exit code 2. Messages name the file (or option) and the problem.
"""

from __future__ import annotations


class GreenscapesError(Exception):
    """Base class of all errors that the user can fix."""


class InputError(GreenscapesError):
    """An input file is missing, unreadable, of the wrong format or has no usable content."""


class ConfigError(GreenscapesError):
    """A command-line option or configuration value is invalid."""


class OutputError(GreenscapesError):
    """The output location cannot be written."""


class ProposerError(GreenscapesError):
    """A layout proposer (a VLM backend) failed or returned a reply that does not validate."""
