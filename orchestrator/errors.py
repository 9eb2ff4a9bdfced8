"""The orchestrator's one root error type, and the CLI's exit statuses.

Every error the orchestrator raises on purpose is a :class:`RendezvousError`. It carries what the
``rendezvous`` command prints (one line per problem), the exit status it ends with, and where the
problem is (file, component, variable), so that a caller of the Python API can tell the same things
the command line says::

    try:
        run(settings)
    except RendezvousError as exc:
        print(exc.exit_status, exc.file, exc.component, exc.variable)
        print("\\n".join(exc.problems))

:class:`InputError` (exit status 2) is bad input: a file, an option or a value the user can fix.
Any other :class:`RendezvousError` (exit status 1) is a run, a tool or a build that failed.
"""

from __future__ import annotations

#: Exit statuses of the ``rendezvous`` command.
EXIT_FAILED, EXIT_BAD_INPUT = 1, 2

#: The most characters of a user's value that a message quotes.
QUOTE_LIMIT = 200


def shorten(text, limit: int = QUOTE_LIMIT, both_ends: bool = False) -> str:
    """``text`` as a message quotes it: at most about ``limit`` characters.

    By default the start is kept and the cut is said with the full length (``abc... (5000 characters)``);
    ``both_ends`` keeps both ends, cut in the middle (``abc…xyz``, exactly ``limit`` characters): for a
    name whose end matters (a path, an archive member).
    """
    text = str(text)
    if len(text) <= limit:
        return text
    if both_ends:
        half = (limit - 1) // 2
        return text[:half] + "…" + text[-(limit - 1 - half):]
    return f"{text[:limit]}... ({len(text)} characters)"


class RendezvousError(Exception):
    """An error of this project's orchestrator: its problems, exit status and context.

    Parameters
    ----------
    problems : str or iterable of str
        What went wrong, one line each (all the problems found, when a check collects them).
    file, component, variable : str, optional
        Where: the file (a system, an archive, a results folder...), the system's component and its
        variable, when the problem has one. Set as attributes; a line of ``problems`` already names them.

    Attributes
    ----------
    problems : list of str
        Each line cut to :attr:`MAX_LINE` characters (a line that quotes a huge user value says its
        length instead).
    exit_status : int
        The ``rendezvous`` command's exit status for this error: 1 (:data:`EXIT_FAILED`) here,
        2 (:data:`EXIT_BAD_INPUT`) for an :class:`InputError`.
    """

    exit_status = EXIT_FAILED
    #: The longest problem line kept.
    MAX_LINE = 600

    def __init__(self, problems, *, file=None, component=None, variable=None):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = [shorten(p, self.MAX_LINE) for p in problems]
        self.file, self.component, self.variable = file, component, variable
        super().__init__("\n".join(self.problems))


class InputError(RendezvousError):
    """Bad input (exit status 2): a system file, an option, a value or a folder the user can fix."""

    exit_status = EXIT_BAD_INPUT


class UsageError(InputError):
    """A command-line option or argument that cannot be used (exit status 2)."""
