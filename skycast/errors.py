"""Exceptions raised across skycast. Every message names the offending file, field or time."""


class SkycastError(Exception):
    """Base class of all skycast errors."""


class ConfigError(SkycastError, ValueError):
    """A configuration file or mapping is invalid (unknown key, wrong type, bad value)."""


class BadInputError(SkycastError, ValueError):
    """Input data (an image, a bracket, a sensor file) is unusable.

    Parameters
    ----------
    source : str
        The file, URI or record the problem was found in.
    reason : str
        What is wrong, in words a user can act on.
    """

    def __init__(self, source: str, reason: str):
        self.source = str(source)
        self.reason = reason
        super().__init__(f"{self.source}: {reason}")


class UsagePathError(SkycastError):
    """A path given on the command line that does not exist or is of the wrong kind (a file
    where a folder is expected, a folder where a file is): a usage error (exit 2), named."""
