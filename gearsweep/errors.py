"""The project's error types: every user mistake raises one of them with a one-line message
that names the key (or file, or path), the value and what is allowed. The CLI turns them into
that line on stderr and exit code 2."""


class InputError(ValueError):
    """A setting outside its allowed range; the message names the key, value and range."""


class StudyError(InputError):
    """A study file that cannot be run: the message names the file, the table and the key."""


class DatasetError(InputError):
    """A dataset directory that cannot be used as asked (another study, locked, damaged)."""
