"""The compile settings shared by every arm-angle kernel, and the guard of their disk cache.

``cache=True`` keeps compiled code between processes (the one-time cost is reported apart).
``error_model="numpy"`` lets division by zero give inf/NaN instead of raising. ``_nrt=False``
compiles without numba's reference-counting runtime: the kernels only read and write arrays
their caller owns and never allocate, and dropping the per-call reference counting of array
arguments (atomic operations) made a solve about 1.7× faster when measured here.

A kernel is compiled once per tuple of argument *types*, never per constant: numba would
otherwise compile a kernel called from another kernel with a literal argument (``vec(a, 31)``,
``_pair(tab, 2, …)``, a ``True`` flag) once for every distinct value (the type
``Literal[int](31)``), and then every kernel it calls with that value, each specialisation a
full compilation of the same machine code up to folded constants. :class:`KernelDispatcher`
types such a call with the constant's plain type (``int64``, ``bool``), so every call site
shares one compiled kernel; the arithmetic is the same (no fast-math, nothing reassociated),
so the answers are bit for bit those of per-constant code. A kernel's mode argument can keep
its specialisation per value (``@kernel(literal=("mode",))``: the solve's search, whose
optimal and grid modes then each compile without the other's code).

Each kernel compiled apart is a library whose final LLVM module holds its own code and that of
every kernel it calls, optimised and turned into machine code again; a thin kernel (a few
lines around calls of big ones, such as a mode's wrapper) would repeat all of its callees'
work. Such kernels are declared ``@kernel(inline=True)``: numba inlines their body into each
kernel that calls them (``inline="always"``), and compiles them apart only when Python calls
them. Inlining a kernel of any size would multiply its own compile work by its call sites, so
it is kept to the thin ones.

A kernel compiled apart also gets numba's CPython wrapper (the code that unboxes Python
arguments and boxes the result), lowered and optimised with it, although compiled code calls
the kernel directly. :func:`kernel` therefore makes two dispatchers of each kernel that is not
inlined: the one the module exports, which Python calls (compiled with the wrapper, on its
first Python call), and its ``internal`` twin, compiled with ``no_cpython_wrapper`` and cached
apart (its function's qualified name ends in ``.internal``): where compiled code refers to the
kernel, numba types it as the twin (:attr:`KernelDispatcher._numba_type_`), so every kernel
called only from other kernels is compiled once, without a wrapper (about a sixth of the solve
kernels' compile time). The twin is the same code: the answers are those of the kernel.

numba keys a cached kernel on its own file's contents, yet the compiled code of a kernel also
contains the kernels and constants it uses from the package's other files: after an edit there,
the cache would silently serve the old code. Every kernel is therefore registered here, and
:func:`refresh_stale_cache` (run when the package is imported) empties the cache of all of them
when any kernel source changed since the last import.
"""

from __future__ import annotations

import hashlib
import inspect
import os
import types as pytypes
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from numba.core import types
from numba.core.registry import CPUDispatcher

KERNEL_SOURCES = ("jit.py", "linalg.py", "closed_form.py", "intervals.py", "refine.py",
                  "kernels.py", "tracking/boxes.py", "tracking/smoothing.py",
                  "tracking/reachable.py", "online.py")
KERNELS: list[Any] = []
"""Every dispatcher made by :func:`kernel` (and :func:`register`)."""

OPTIONS = {"nopython": True, "boundscheck": None, "error_model": "numpy", "_nrt": False,
           "no_cfunc_wrapper": True}
"""numba's target options of every kernel: those of ``njit(error_model="numpy", _nrt=False)``,
without the C-callable wrapper (``no_cfunc_wrapper``: used only where a kernel is passed as a
first-class function value, which none is)."""


class KernelDispatcher(CPUDispatcher):
    """numba's CPU dispatcher, except that a call from compiled code is typed with the plain
    types of its literal arguments (module docstring): one specialisation per argument types;
    the arguments at :attr:`literal_positions` keep their literal type (a specialisation per
    value, for a mode whose branches the compiler then drops)."""

    literal_positions: frozenset[int] = frozenset()
    internal: KernelDispatcher | None = None
    """The twin that compiled code calls instead of this dispatcher (:func:`kernel`), or None:
    this one."""

    @property
    def _numba_type_(self):
        """numba's type of this kernel where compiled code refers to it: that of its
        :attr:`internal` twin when it has one (so a call from compiled code is typed, compiled
        and linked as a call of the twin)."""
        return types.Dispatcher(self if self.internal is None else self.internal)

    def get_call_template(self, args, kws):
        keep = self.literal_positions
        args = tuple(a if i in keep else types.unliteral(a) for i, a in enumerate(args))
        kws = {k: types.unliteral(v) for k, v in kws.items()}
        return super().get_call_template(args, kws)


def kernel(function=None, *, inline: bool = False, literal: tuple[str, ...] = ()):
    """Decorator of a compiled kernel (see the module docstring): compiled on its first call,
    cached on disk (``cache=True``). ``@kernel(inline=True)``: a thin kernel, inlined into
    every kernel that calls it instead of compiled apart. ``literal``: names of arguments
    that keep a specialisation per constant value (a mode: the other modes' code is dropped
    from each specialisation)."""
    if function is None:
        return lambda f: kernel(f, inline=inline, literal=literal)
    positions = frozenset()
    if literal:
        names = list(inspect.signature(function).parameters)
        positions = frozenset(names.index(name) for name in literal)
    if inline:
        return _kernel_dispatcher(function, dict(OPTIONS, inline="always"), positions)
    dispatcher = _kernel_dispatcher(function, OPTIONS, positions)
    dispatcher.internal = _kernel_dispatcher(_internal_copy(function),
                                             dict(OPTIONS, no_cpython_wrapper=True), positions)
    return dispatcher


def _kernel_dispatcher(function, options: dict, positions: frozenset[int]) -> KernelDispatcher:
    """A registered, cached :class:`KernelDispatcher` of ``function`` with target options
    ``options`` and literal argument positions ``positions``."""
    dispatcher = KernelDispatcher(py_func=function, locals={}, targetoptions=dict(options))
    dispatcher.literal_positions = positions
    dispatcher.enable_caching()
    return register(dispatcher)


def _internal_copy(function):
    """``function`` as a new function object (the same code, globals, defaults and closure)
    whose qualified name ends in ``.internal``: numba names a kernel's disk cache after its
    function's qualified name, so a kernel and its internal twin keep apart caches."""
    copy = pytypes.FunctionType(function.__code__, function.__globals__, function.__name__,
                                function.__defaults__, function.__closure__)
    copy.__qualname__ = f"{function.__qualname__}.internal"
    copy.__doc__, copy.__module__ = function.__doc__, function.__module__
    copy.__kwdefaults__ = function.__kwdefaults__
    return copy


def plain_kernel(function):
    """Decorator of a compiled function with numba's default settings (those of
    ``njit(cache=True)``: its reference-counting runtime included, so the function may allocate;
    Python's error model), typed like :func:`kernel`: one specialisation per argument types, a
    literal argument of a call from compiled code typed by its plain type, and compiled code
    calling an internal twin without numba's CPython wrapper (module docstring). For the
    project's kernels outside the arm-angle solver (not registered in :data:`KERNELS`: no
    arm-angle source is compiled into them)."""
    options = {"nopython": True, "boundscheck": None}
    dispatcher = KernelDispatcher(py_func=function, locals={}, targetoptions=options)
    dispatcher.enable_caching()
    dispatcher.internal = KernelDispatcher(py_func=_internal_copy(function), locals={},
                                           targetoptions=dict(options, no_cpython_wrapper=True))
    dispatcher.internal.enable_caching()
    return dispatcher


class OneSignatureDispatcher(KernelDispatcher):
    """A :class:`KernelDispatcher` for a function called from Python only, compiled for one
    tuple of argument types (:attr:`signature`) on its first call: its arrays typed with
    layout ``'A'`` (and read-only where only read) accept any layout (and a writable array),
    so that library output of either memory order shares one compiled function. After that
    compilation no other is made: numba's dispatch converts every later call to it (the
    conversions of an array to ``'A'`` and to read-only are safe ones; the arithmetic is the
    same for every layout). A call that cannot be converted raises numba's ``TypeError``."""

    signature: tuple = ()

    def _compile_for_args(self, *args, **kws):
        self.compile(self.signature)
        self.disable_compile()
        return self


def one_signature(signature: tuple):
    """Decorator: :func:`plain_kernel` compiled for ``signature`` only, on its first call
    (:class:`OneSignatureDispatcher`)."""

    def wrap(function):
        dispatcher = OneSignatureDispatcher(py_func=function, locals={},
                                            targetoptions={"nopython": True, "boundscheck": None})
        dispatcher.signature = tuple(signature)
        dispatcher.enable_caching()
        return dispatcher

    return wrap


def register(dispatcher):
    """Add a cached dispatcher compiled with other settings to the cache guard."""
    KERNELS.append(dispatcher)
    return dispatcher


def refresh_stale_cache(directory: Path | None = None,
                        kernels: Iterable[Any] | None = None) -> bool:
    """Empty the disk cache of every kernel when the kernel sources in ``directory`` (default:
    this package) differ from those recorded at the last import (``__pycache__/
    kernel_sources.sha256``), so that each kernel is compiled afresh once. Returns whether it
    did; where the record cannot be written (a read-only install, whose sources do not change)
    nothing is done."""
    here = Path(__file__).resolve().parent if directory is None else Path(directory)
    digest = hashlib.sha256(b"".join((here / name).read_bytes()
                                     for name in KERNEL_SOURCES)).hexdigest()
    marker = here / "__pycache__" / "kernel_sources.sha256"
    try:
        if marker.read_text() == digest:
            return False
    except OSError:
        pass
    pending = marker.with_suffix(".tmp")
    try:
        marker.parent.mkdir(exist_ok=True)
        pending.write_text(digest)
        for dispatcher in KERNELS if kernels is None else kernels:
            dispatcher._cache.flush()  # numba's own step in Dispatcher.recompile()
    except OSError:  # keep no record, so that the flush is tried again next time
        pending.unlink(missing_ok=True)
        return False
    os.replace(pending, marker)  # atomic: the record appears only after every flush
    return True
