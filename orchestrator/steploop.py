"""The master's compiled loop run in C: no Python between the FMI calls of a macro step.

:class:`orchestrator.master.Simulation` compiles each macro step into a flat
list of FMI 2.0 calls bound to preallocated ctypes arrays. With no observer to
call between steps, :class:`NativeLoop` runs those same calls from a small C
function (``orchestrator/native/steploop.c``): the same FMI functions, the same
arguments, in the same order, so that every value is the same, bit for bit, as
the Python loop's (a test compares them). It runs the macro steps in chunks of
:data:`CHUNK` so that Ctrl-C is still seen between chunks.

The library is compiled once per machine with the C compiler the FMU build
uses (:func:`fmus.build.c_compiler`) into a cache folder
(``$RENDEZVOUS_CACHE``, else ``~/.cache/rendezvous``, else a temporary one),
keyed by the source and the compiler. Without a compiler, or with
``RENDEZVOUS_NATIVE_LOOP=0``, the master runs its Python loop instead; the
results are the same.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import subprocess
import sys
import tempfile
from pathlib import Path

SOURCE = Path(__file__).resolve().parent / "native" / "steploop.c"

#: Macro steps per call into C (Ctrl-C is handled between two calls).
CHUNK = 4096

#: Environment variable: ``0`` turns the C loop off (the Python loop runs instead).
ENV_SWITCH = "RENDEZVOUS_NATIVE_LOOP"

RW, STEP, AFFINE = 0, 1, 2


class _Op(ctypes.Structure):
    """``struct rdv_op`` of steploop.c."""

    _fields_ = [("kind", ctypes.c_int), ("fn", ctypes.c_void_p), ("comp", ctypes.c_void_p),
                ("vr", ctypes.c_void_p), ("n", ctypes.c_size_t), ("values", ctypes.c_void_p),
                ("h", ctypes.c_double), ("seq", ctypes.c_void_p), ("factor", ctypes.c_void_p),
                ("offset", ctypes.c_void_p), ("out", ctypes.c_void_p)]


class NativeLoopUnavailable(RuntimeError):
    """The C loop could not be built or loaded (the message says why); the Python loop runs instead."""


_lib = None
_lib_error = None


def enabled() -> bool:
    """Whether the C loop may be used (``RENDEZVOUS_NATIVE_LOOP`` is not ``0``)."""
    return os.environ.get(ENV_SWITCH, "1").strip() not in ("0", "false", "no", "off")


def _cache_dir() -> Path:
    for d in (os.environ.get("RENDEZVOUS_CACHE"), os.path.join(os.path.expanduser("~"), ".cache", "rendezvous")):
        if d:
            try:
                os.makedirs(d, exist_ok=True)
                if os.access(d, os.W_OK):
                    return Path(d)
            except OSError:
                pass
    return Path(tempfile.gettempdir())


def library():
    """The loaded C library (built on first use); raises :class:`NativeLoopUnavailable`."""
    global _lib, _lib_error
    if _lib is not None:
        return _lib
    if _lib_error is not None:
        raise NativeLoopUnavailable(_lib_error)
    try:
        from fmus.build import BuildError, c_compiler

        try:
            cc = c_compiler()
        except BuildError as exc:
            raise NativeLoopUnavailable(str(exc)) from None
        src = SOURCE.read_bytes()
        key = hashlib.sha256(src + repr(cc).encode() + sys.platform.encode()).hexdigest()[:16]
        path = _cache_dir() / f"steploop-{key}.so"
        if not path.exists():
            tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
            cmd = cc + ["-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-Wall", str(SOURCE),
                        "-o", str(tmp)]
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0:
                raise NativeLoopUnavailable(f"compiling {SOURCE.name} failed ({' '.join(cmd)}):\n{r.stderr}")
            os.replace(tmp, path)
        lib = ctypes.CDLL(str(path))
        fn = lib.rdv_run
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_long,
                       ctypes.c_double, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        _lib = lib
        return lib
    except NativeLoopUnavailable as exc:
        _lib_error = str(exc)
        raise
    except OSError as exc:
        _lib_error = f"loading the C loop failed: {exc}"
        raise NativeLoopUnavailable(_lib_error) from None


def _address(x) -> int:
    return ctypes.addressof(x)


class NativeLoop:
    """The ops of a compiled plan as C structs, and the C call that runs them.

    Parameters
    ----------
    cycles : list of list of callables
        The compiled macro steps (``Simulation._compile``): raw FMI calls
        (``functools.partial`` over ctypes functions of the FMUs), affine maps
        (``master._Affine``) and log clears (bound ``list.clear``, left out here:
        ``seq`` tags the log lines instead).
    time : ctypes.c_double
        The time argument the Python loop sets before each macro step.
    seq : ctypes.c_long
        Incremented before every ``fmi2DoStep``.
    affine_type : type
        ``master._Affine``.
    """

    def __init__(self, cycles, time, seq, affine_type):
        self.lib = library()
        self.time, self.seq = time, seq
        self._keep = []  # every ctypes object a struct points to
        self.py_ops = []  # per cycle, the Python op behind each C op (for the error of a failing call)
        arrays = []
        for ops in cycles:
            structs, behind = [], []
            for op in ops:
                s = self._struct(op, affine_type)
                if s is not None:
                    structs.append(s)
                    behind.append(op)
            arr = (_Op * max(1, len(structs)))(*structs)
            arrays.append(arr)
            self.py_ops.append(behind)
        self._arrays = arrays
        self.period = len(cycles)
        self._cycles = (ctypes.c_void_p * self.period)(*[_address(a) for a in arrays])
        self._counts = (ctypes.c_long * self.period)(*[len(b) for b in self.py_ops])
        self._k_at, self._op_at = ctypes.c_long(0), ctypes.c_long(0)

    def _struct(self, op, affine_type):
        if isinstance(op, affine_type):
            n = len(op.factor)
            factor, offset = (ctypes.c_double * n)(*op.factor), (ctypes.c_double * n)(*op.offset)
            self._keep += [factor, offset, op.values, op.out]
            return _Op(kind=AFFINE, n=n, values=_address(op.values), factor=_address(factor),
                       offset=_address(offset), out=_address(op.out))
        if not isinstance(op, functools.partial):
            return None  # a log clear
        fn = ctypes.cast(op.func, ctypes.c_void_p).value
        args = op.args
        self._keep.append(op)
        comp = args[0].value
        if isinstance(args[1], ctypes.c_double):  # fmi2DoStep(c, time, h, noSetFMUStatePriorToCurrentPoint)
            return _Op(kind=STEP, fn=fn, comp=comp, h=args[2].value, seq=_address(self.seq))
        vr, n, values = args[1], args[2].value, args[3]
        return _Op(kind=RW, fn=fn, comp=comp, vr=_address(vr), n=n, values=_address(values))

    def run(self, k0: int, k1: int, t0: float, H: float):
        """Run macro steps ``k0 .. k1 - 1``: ``(status, k, op)``; status 0, or the failing call's (op: its Python op)."""
        st = self.lib.rdv_run(_address(self._cycles), _address(self._counts), self.period, k0, k1, t0, H,
                              _address(self.time), _address(self._k_at), _address(self._op_at))
        k = self._k_at.value
        if st == 0:
            return 0, k, None
        return st, k, self.py_ops[k % self.period][self._op_at.value]
