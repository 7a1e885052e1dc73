"""scipy.sparse imported without the numpy submodules that its array-API shim drags in and nothing uses.

scipy (1.15 on) builds ``scipy._lib.array_api_compat.numpy``, a clone of numpy's namespace, when
scipy.sparse is first imported: ``from numpy import *`` and a ``getattr`` of every name ``dir(numpy)``
lists, which imports numpy's lazily loaded submodules (numpy.f2py, numpy.testing and with it unittest,
numpy.ma, numpy.random, numpy.polynomial, ...). That is about a third of what scipy.sparse costs a
``kinskel extract`` process (0.1-0.15 s of CPU on the 2-core machine, load 3), for modules no stage
reads. Importing this module builds the clone with those submodules left out of numpy's ``__all__``
and ``dir`` for the moment of the import only; the clone then finds them on first use, as numpy itself
does (a module ``__getattr__``), so its names are all there. Where scipy is imported already, or the
shim is not where scipy 1.17 keeps it, nothing is done."""

from __future__ import annotations

import sys

_LAZY = ("f2py", "testing", "ma", "random", "polynomial", "ctypeslib", "char", "rec", "strings")
_SHIM = "scipy._lib.array_api_compat.numpy"


def _lean_import() -> None:
    if _SHIM in sys.modules:
        return
    import numpy

    namespace = vars(numpy)
    lazy = {name for name in _LAZY if f"numpy.{name}" not in sys.modules}
    saved_all, saved_dir = namespace.get("__all__"), namespace.get("__dir__")
    if not lazy or saved_all is None or saved_dir is None:
        return
    try:
        namespace["__all__"] = [name for name in saved_all if name not in lazy]
        namespace["__dir__"] = lambda: [name for name in saved_dir() if name not in lazy]
        try:
            import scipy._lib.array_api_compat.numpy as shim
        except ImportError:  # another scipy's layout: its own import, later, as it comes
            return
    finally:
        namespace["__all__"], namespace["__dir__"] = saved_all, saved_dir
    if "__getattr__" in vars(shim):
        return

    def __getattr__(name: str):
        if name in lazy:
            value = getattr(numpy, name)  # numpy's own lazy import
            setattr(shim, name, value)
            return value
        raise AttributeError(f"module {shim.__name__!r} has no attribute {name!r}")
    shim.__getattr__ = __getattr__


_lean_import()
