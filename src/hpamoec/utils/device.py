"""Torch device selection: ``"auto"`` picks CUDA when present; bad names are one-line errors."""

from __future__ import annotations

import os
import re
import sys

_DEVICE = re.compile(r"^(auto|cpu|mps|cuda(:\d+)?)$")


def check_device(device: str, what: str = "--device") -> str:
    """``device`` if it names a usable torch device: auto, cpu, cuda, cuda:N (needs CUDA and that
    many GPUs) or mps (needs Apple's MPS); ValueError naming ``what`` and the rule otherwise."""
    if not isinstance(device, str) or not _DEVICE.match(device.strip()):
        raise ValueError(f"{what} {device!r}: expected auto, cpu, cuda, cuda:N or mps")
    device = device.strip()
    if device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise ValueError(f"{what} {device}: CUDA is not available on this machine (torch "
                             f"{torch.__version__}); use --device cpu or auto")
        index = int(device.split(":")[1]) if ":" in device else 0
        if index >= torch.cuda.device_count():
            raise ValueError(f"{what} {device}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    if device == "mps":
        import torch

        if not (getattr(torch.backends, "mps", None) and torch.backends.mps.is_available()):
            raise ValueError(f"{what} mps: Apple's MPS is not available on this machine; use --device cpu or auto")
    return device


#: the most torch threads a command may ask for: beyond the cores of any one machine (100000 threads
#: would be started and thrash rather than fail)
MAX_THREADS = 256


def check_threads(n: int | None, what: str = "--torch-threads") -> None:
    """``n`` must be None or an integer in [0, MAX_THREADS] (0 = torch's default): a one-line
    ValueError naming ``what`` otherwise."""
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or not 0 <= n <= MAX_THREADS):
        raise ValueError(f"{what} {n!r}: expected an integer in [0, {MAX_THREADS}] (0 = torch's default)")


DEFAULT_THREADS = 1  # the one thread rule of every command (docs/performance.md, "Threads")
_threads_chosen = False  # set_torch_threads ran, or an agent applied the library's rule


def set_torch_threads(n: int | None = DEFAULT_THREADS, what: str = "--torch-threads") -> int | None:
    """The thread rule of every ``hpamoec`` command: torch (and the OpenMP/MKL pools under it) runs
    ``n`` threads; None: the default, 1; 0: torch's own default (one per core). Returns the count set
    (None for 0).

    One thread, because on shared cores a second one made the update 2.5-46x slower and evaluation
    10-20x slower (docs/performance.md). Before torch is imported this only sets OMP_NUM_THREADS and
    MKL_NUM_THREADS, which torch reads when it loads, so a command that never runs a model does not
    pay for importing torch; the worker processes it starts inherit them."""
    global _threads_chosen
    n = DEFAULT_THREADS if n is None else n
    check_threads(n, what)
    _threads_chosen = True
    if not n:
        return None
    for key in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[key] = str(int(n))
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(int(n))
    return int(n)


def user_set_threads() -> str | None:
    """How this process chose torch's thread count itself, in words; None if it did not: by
    OMP_NUM_THREADS or MKL_NUM_THREADS in the environment (the CLI's workers inherit these too),
    or by ``torch.set_num_threads`` (torch's count differs from its default, which is its inter-op
    pool's size until that is set too)."""
    for key in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        if os.environ.get(key, "").strip():
            return f"{key}={os.environ[key].strip()}"
    import torch

    if torch.get_num_threads() != torch.get_num_interop_threads():
        return f"torch.set_num_threads({torch.get_num_threads()})"
    return None


def library_threads() -> int | None:
    """The thread rule of the Python API, applied when an agent is built (HPAMoEC, a population's
    members, SB3Agent): torch runs :data:`DEFAULT_THREADS` (1) thread, as every ``hpamoec``
    command, unless the process chose a count itself (:func:`user_set_threads`) or already called
    :func:`set_torch_threads`. Decided once per process, at the first agent: a
    ``torch.set_num_threads`` after that is left alone. Returns the count it set (None: left
    alone). docs/performance.md, "Threads"."""
    global _threads_chosen
    if _threads_chosen:
        return None
    _threads_chosen = True
    if user_set_threads() is not None:
        return None
    import torch

    torch.set_num_threads(DEFAULT_THREADS)
    return DEFAULT_THREADS


def resolve_device(device: str = "auto"):
    import torch

    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(check_device(device))
