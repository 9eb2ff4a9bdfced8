"""The recorder's CSV rows, formatted in the run's own process or in a writer process beside it.

A row is written as Python's ``repr`` of each float, comma-separated, ended by
``\\r\\n``: the bytes :func:`csv.writer` writes for these fields (tested), in
less time (``csv.writer`` took 1.5 to 2 times as long, in ``rendezvous bench
--item profile``'s ``recorder: CSV``). Formatting is most of
what recording costs (about 20 us for a row of 45 floats, against a macro
step of about 300 us for ``docking-6dof``), and it is the same work whoever
does it, so a long run hands it to a writer process: the recorder sends each
block of rows as raw IEEE doubles through a pipe, and the writer, this file
run by the same interpreter (``python -I -S csvwriter.py``, standard library
only), formats and appends them. The file is byte for byte the one the run's
own process writes (:class:`InlineWriter`); the run goes on meanwhile, on
another core when there is one. The CPU time is the same either way.

The writer runs in a session of its own, so a Ctrl-C at the terminal does not
reach it; it ends when the pipe closes (the recorder closes it when the run
ends, however it ends; if the run's process dies, the pipe closes with it), after writing every row it received.
"""

from __future__ import annotations

import array
import os
import subprocess
import sys

#: A run of at least this many recorded rows gets a writer process (below it, the start-up is not worth it).
PROCESS_ROWS = 2000


def format_rows(values, width: int) -> str:
    """The CSV lines of ``values`` (floats, ``width`` per row, row after row)."""
    return "".join([",".join(map(repr, values[i:i + width])) + "\r\n" for i in range(0, len(values), width)])


class CsvWriterError(OSError):
    """The rows could not be written: names the file and the reason."""


class InlineWriter:
    """Formats and appends rows in this process."""

    def __init__(self, path):
        self.path = path
        self._fh = open(path, "a", newline="")

    def write(self, block):
        """Append the rows of ``block`` (a 2-D float array) and flush."""
        rows = block.tolist()
        self._fh.write("".join([",".join(map(repr, r)) + "\r\n" for r in rows]))
        self._fh.flush()

    def close(self):
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class ProcessWriter:
    """Sends rows to a writer process that formats and appends them (see the module docstring).

    Raises
    ------
    CsvWriterError
        From :meth:`write` or :meth:`close` when the writer process failed (its message, e.g. no space left).
    """

    def __init__(self, path, width: int):
        self.path, self.width = path, int(width)
        kw = {"start_new_session": True} if os.name == "posix" else \
            {"creationflags": getattr(subprocess, "CREATE_NEW_PROCESS_GROUP", 0)}
        self._proc = subprocess.Popen([sys.executable, "-I", "-S", os.path.abspath(__file__), str(path),
                                       str(self.width)], stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.PIPE, **kw)

    def write(self, block):
        """Send the rows of ``block`` (a 2-D float array of ``width`` columns)."""
        n = len(block)
        try:
            self._proc.stdin.write(n.to_bytes(8, "little") + block.astype("<f8", copy=False).tobytes())
            self._proc.stdin.flush()
        except (BrokenPipeError, OSError):
            raise self._failure() from None

    def _failure(self):
        try:
            self._proc.stdin.close()
        except OSError:
            pass
        err = self._proc.stderr.read().decode("utf-8", "replace").strip()
        code = self._proc.wait()
        return CsvWriterError(f"{self.path}: the CSV writer process ended with status {code}"
                              + (f": {err.splitlines()[-1]}" if err else ""))

    def close(self):
        """Close the pipe and wait until every row sent is in the file."""
        if self._proc is None:
            return
        proc, self._proc = self._proc, None
        try:
            proc.stdin.close()
        except OSError:
            pass
        err = proc.stderr.read().decode("utf-8", "replace").strip()
        code = proc.wait()
        if code != 0:
            raise CsvWriterError(f"{self.path}: the CSV writer process ended with status {code}"
                                 + (f": {err.splitlines()[-1]}" if err else ""))


def _serve(path, width):
    """The writer process: blocks from stdin (a row count, then the rows as little-endian doubles) to ``path``."""
    inp = sys.stdin.buffer
    with open(path, "a", newline="") as fh:
        while True:
            head = inp.read(8)
            if len(head) < 8:
                return
            n = int.from_bytes(head, "little")
            data = inp.read(n * width * 8)
            if len(data) < n * width * 8:  # the run's process died in the middle of a block: keep whole rows
                data = data[:len(data) // (width * 8) * width * 8]
            a = array.array("d")
            a.frombytes(data)
            if sys.byteorder != "little":
                a.byteswap()
            fh.write(format_rows(a.tolist(), width))
            fh.flush()


if __name__ == "__main__":
    _serve(sys.argv[1], int(sys.argv[2]))
