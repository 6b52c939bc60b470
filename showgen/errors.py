"""The one error type the CLI turns into a clear message and a non-zero exit."""


class ShowgenError(Exception):
    """A problem the operator can fix; the message names the cause and the fix."""


class ConfigError(ShowgenError):
    """show.yaml (or another input file) is wrong: names the key, the line, what is allowed."""


class UnsafeShowError(ShowgenError):
    """The validator found a violation; missions are not written."""


class WriteError(ShowgenError, OSError):
    """An output could not be written (a full disk, a read-only folder): one line naming the
    path and the cause. Also an OSError, for callers that catch those."""
