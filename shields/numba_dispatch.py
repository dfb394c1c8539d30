"""Which implementation the shields run: the compiled kernels (numba) or the readable references.

``KIWI_KERNELS`` chooses, as it does for the simulator's compiled substep
loop (the same variable and the same choices):

* ``reference``: the references, which are the specification (the batched
  numpy step, the one-robot plain-float path of :mod:`shields.reserve_fast`);
* ``numba``: the compiled kernels (an ImportError without numba);
* unset or ``auto``: the compiled kernels when numba imports, else the
  references with one warning per process.

Both give the same floats (``tests/shields/test_shield_kernels.py``). numba is
imported on first use, never by ``import shields``: importing it costs more
than the whole shields layer, and a real robot's controller may not have it
(the core needs only numpy and PyYAML).
"""

from __future__ import annotations

import os
import warnings
from typing import Any

__all__ = ["KERNELS_ENV", "KERNEL_CHOICES", "compiled_kernels", "kernel_choice", "uncounted"]

#: The environment variable that picks the kernels (shared with the simulator's compiled kernels).
KERNELS_ENV = "KIWI_KERNELS"
#: Its values; unset is ``auto``.
KERNEL_CHOICES: tuple[str, ...] = ("auto", "numba", "reference")

_numba: bool | None = None  # whether numba imported (None: not tried yet)


def kernel_choice() -> str:
    """The ``KIWI_KERNELS`` choice (``auto`` when unset).

    Raises:
        ValueError: it holds something else (the message lists the choices).
    """
    choice = os.environ.get(KERNELS_ENV, "").strip().lower() or "auto"
    if choice not in KERNEL_CHOICES:
        raise ValueError(f"{KERNELS_ENV}={choice!r} is not a kernel choice; choose one of: {', '.join(KERNEL_CHOICES)}")
    return choice


def compiled_kernels() -> bool:
    """Whether the shields should run their compiled kernels (read when a shield first filters).

    Imports numba the first time it is asked (and warns once per process when
    ``auto`` finds it missing).

    Raises:
        ImportError: ``KIWI_KERNELS=numba`` and numba is not importable.
        ValueError: ``KIWI_KERNELS`` is not one of :data:`KERNEL_CHOICES`.
    """
    global _numba
    choice = kernel_choice()
    if choice == "reference":
        return False
    if _numba is None:
        try:
            import numba  # noqa: F401
        except ImportError as exc:
            _numba = False
            if choice == "auto":
                warnings.warn(
                    f"numba is not importable ({exc}): the shields run their reference implementations, "
                    "several times slower; pip install 'kiwi-reserve[fast]' for the compiled kernels",
                    RuntimeWarning,
                    stacklevel=3,
                )
        else:
            _numba = True
    if not _numba and choice == "numba":
        raise ImportError(f"{KERNELS_ENV}=numba needs numba: pip install 'kiwi-reserve[fast]'")
    return _numba


def uncounted(**options: Any) -> dict[str, Any]:
    """numba's compile ``options`` for code that allocates no array, without numba's reference counting.

    With its reference counting (the NRT) numba counts every array handed to a
    function in and out with an atomic operation, which costs more than a small
    kernel's arithmetic. Code that allocates nothing needs no counting: ``_nrt``
    turns it off, the option numba's own allocation-free helpers and tests use.
    It is private, so a numba that no longer knows it gets ``options`` as given:
    slower, the same floats. Call it only where numba is importable.
    """
    import numba.core.cpu

    if hasattr(numba.core.cpu.CPUTargetOptions, "_nrt"):
        return {**options, "_nrt": False}
    return dict(options)
