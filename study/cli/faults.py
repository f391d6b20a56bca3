"""Exit codes and the one-line messages of faults that are not bad input: an operating-system
error (read-only or full file system, a path that is a file, permissions) and, as a last
resort, an unexpected error. The table of faults is in ``docs/study.md`` ("Faults and what
happens")."""

from __future__ import annotations

import errno

#: Bad input or a refusal (a key, a study file, a dataset that cannot be used as asked).
EXIT_INPUT = 2
#: The file system refused (read-only, full, permissions, a file where a folder belongs).
EXIT_IO = 3
#: An unexpected error (a bug): one line, ``GEARSWEEP_TRACEBACK=1`` shows the traceback.
EXIT_INTERNAL = 1
#: The reader of stdout closed the pipe (``| head``): 128 + SIGPIPE, as a shell reports it.
EXIT_BROKEN_PIPE = 141
#: Ctrl-C outside a run's computing loop (a run itself exits 128 + the signal).
EXIT_INTERRUPTED = 130

_HINTS = {
    errno.ENOSPC: "the disk is full: free space and run the same command again (complete "
    "parts are kept)",
    errno.EDQUOT: "the disk quota is exceeded: free space and run the same command again",
    errno.EROFS: "the file system is read-only: make it writable or choose another path "
    "(--output, --out)",
    errno.EACCES: "permission denied: make it writable or choose another path",
    errno.EPERM: "not permitted: make it writable or choose another path",
    errno.EEXIST: "a file is in the way: remove it or choose another path",
    errno.ENOTDIR: "a file stands where a folder belongs: remove it or choose another path",
    errno.EISDIR: "it is a folder, not a file: choose a file name",
    errno.ENOENT: "no such file or folder: check the path",
}


def os_error_line(err: OSError) -> str:
    """``path: what the OS said: what to do`` for an operating-system error."""
    text = err.strerror or str(err)
    where = err.filename if err.filename is not None else "(file system)"
    hint = _HINTS.get(err.errno, "check the path and the file system, then run again")
    return f"{where}: {text}: {hint}"


def unexpected_line(err: BaseException) -> str:
    """One line for an error that should not happen (please report it)."""
    what = str(err).splitlines()[0] if str(err) else ""
    return (
        f"unexpected {type(err).__name__}: {what} (a bug: please report it; "
        "GEARSWEEP_TRACEBACK=1 shows the traceback)"
    )
