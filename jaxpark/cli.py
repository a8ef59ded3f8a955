"""What every jaxpark command shares at its edge: Ctrl-C ends it with one line, exit status 130.

Two pieces (this module imports nothing heavy, so ``jaxpark/__init__.py`` can call it before
it imports JAX):

- :func:`catch_early_interrupts`, called first thing by the package: in a process started as
  ``python -m jaxpark.X`` (and only there: importing jaxpark elsewhere changes nothing), a
  Ctrl-C that no command code catches (during the imports of JAX, say) prints ``X: interrupted
  (Ctrl-C)`` instead of a traceback, and Python still exits with status 130; and a Ctrl-C that
  lands where Python swallows exceptions (a garbage-collection callback) is remembered
  (:func:`interrupted_early`), so ``train`` still stops.
- :func:`run_main`, for a command's ``__main__`` block::

      if __name__ == "__main__":
          sys.exit(run_main(main, "evaluate"))

  a ``KeyboardInterrupt`` from anywhere inside ``main`` prints ``evaluate: interrupted (Ctrl-C)``
  and returns 130.

The commands write their outputs through :mod:`jaxpark.fileio` (whole or absent), so an
interrupted command leaves no half file. ``python -m jaxpark.train`` handles Ctrl-C itself: it
stops at the next safe point and saves a checkpoint first.

:func:`run_main` also turns on JAX's persistent compilation cache (:func:`use_compilation_cache`,
in ``~/.cache/jaxpark/jax``; ``JAXPARK_CACHE_DIR=DIR`` moves it, ``JAXPARK_CACHE_DIR=off`` turns
it off): a program a command compiled once (a policy's rollout, a training chunk) is loaded
from disk by the next run instead of compiled again.
"""

from __future__ import annotations

import os
import signal
import sys
from typing import Callable, Mapping, Sequence

#: The exit status of a command stopped by Ctrl-C (128 + SIGINT, what shells report).
EXIT_INTERRUPTED = 130

_early = {"command": None, "interrupted": False}


def _command(argv: Sequence[str]) -> str | None:
    """``X`` when ``argv`` (the interpreter's own arguments) runs ``python ... -m jaxpark.X``."""
    argv = list(argv)
    for i, arg in enumerate(argv[1:-1], start=1):
        if arg == "-m":
            module = argv[i + 1]
            return module.split(".", 1)[1] if module.startswith("jaxpark.") else None
        if not arg.startswith("-"):
            return None
    return None


def catch_early_interrupts(argv: Sequence[str] | None = None) -> bool:
    """In a ``python -m jaxpark.X`` process (``argv``: default ``sys.orig_argv``), a SIGINT
    handler that remembers the interrupt before raising ``KeyboardInterrupt`` as Python's does,
    and a ``sys.excepthook`` that answers an uncaught ``KeyboardInterrupt`` with one line.
    Leaves everything alone elsewhere, or when SIGINT is ignored or handled already; True when
    it installed them."""
    command = _command(getattr(sys, "orig_argv", []) if argv is None else argv)
    if command is None or _early["command"] is not None:
        return False
    try:
        if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
            return False

        def handler(signum, frame):
            _early["interrupted"] = True
            raise KeyboardInterrupt

        signal.signal(signal.SIGINT, handler)
    except ValueError:   # not the main thread
        return False
    _early["command"] = command
    previous = sys.excepthook

    def hook(kind, value, traceback):
        if issubclass(kind, KeyboardInterrupt):
            try:
                print(f"\n{command}: interrupted (Ctrl-C)", file=sys.stderr, flush=True)
            except (OSError, ValueError):
                pass
            return
        previous(kind, value, traceback)

    sys.excepthook = hook
    return True


def interrupted_early() -> bool:
    """True when a Ctrl-C came before the command installed its own handler (see
    :func:`catch_early_interrupts`), even one that Python swallowed."""
    return bool(_early["interrupted"])


#: The environment variable that moves the commands' compilation cache (``off``: none).
ENV_CACHE_DIR = "JAXPARK_CACHE_DIR"
#: Programs that compile faster than this (seconds) are not written to the cache.
CACHE_MIN_COMPILE_S = 1.0


def compilation_cache_dir(environ: Mapping[str, str] | None = None) -> str | None:
    """The directory the commands keep JAX's compilation cache in: ``$JAXPARK_CACHE_DIR``, by
    default ``$XDG_CACHE_HOME/jaxpark/jax`` (``~/.cache/jaxpark/jax``); None when the variable
    is ``off`` (or ``0``, ``false``, ``none``, empty)."""
    environ = os.environ if environ is None else environ
    value = environ.get(ENV_CACHE_DIR)
    if value is not None:
        return None if value.strip().lower() in ("", "off", "0", "false", "none") else os.path.expanduser(value)
    home = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(home, "jaxpark", "jax")


def use_compilation_cache(environ: Mapping[str, str] | None = None) -> str | None:
    """Turns on JAX's persistent compilation cache in :func:`compilation_cache_dir` (programs
    that took at least ``CACHE_MIN_COMPILE_S`` to compile) and returns the directory; leaves a
    cache JAX already has alone (``JAX_COMPILATION_CACHE_DIR``, or one set in code) and returns
    it; None when it is off or its directory cannot be made. The cache is keyed by the
    program, the compiler options and the versions of JAX and jaxlib, so a stale entry is never
    loaded; it grows without bound (delete the directory at any time)."""
    import jax

    current = jax.config.jax_compilation_cache_dir
    if current:
        return current
    path = compilation_cache_dir(environ)
    if path is None:
        return None
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)
    return path


def run_main(main: Callable[..., int], name: str, argv: Sequence[str] | None = None) -> int:
    """``main(argv)``'s status, with the compilation cache on (:func:`use_compilation_cache`);
    on ``KeyboardInterrupt`` one line on stderr and 130."""
    try:
        use_compilation_cache()
        return main(argv) if argv is not None else main()
    except KeyboardInterrupt:
        try:
            print(f"\n{name}: interrupted (Ctrl-C)", file=sys.stderr, flush=True)
        except (OSError, ValueError):
            pass
        return EXIT_INTERRUPTED


#: ``--finish`` choices: as the policy was trained, or the Reeds-Shepp finish off or on.
FINISH_CHOICES = ("policy", "none", "reeds_shepp")


def add_finish_argument(parser) -> None:
    """The learned commands' ``--finish``: whether a checked Reeds-Shepp path drives the car to
    the spot once one exists (:mod:`jaxpark.finish`)."""
    parser.add_argument("--finish", choices=FINISH_CHOICES, default="policy",
                        help="learned methods: the Reeds-Shepp finish as the policy was trained with it "
                             "(default, recorded in its policy.json), off (none) or on (reeds_shepp)")


def finish_overrides(choice: str) -> list[str]:
    """The env overrides (``KEY=VALUE``) that ``--finish choice`` stands for (``none`` also turns
    off the lattice guide, which drives the car to where the finish takes over)."""
    if choice not in FINISH_CHOICES:
        raise ValueError(f"--finish must be one of {FINISH_CHOICES}, got {choice!r}")
    return {"policy": [], "none": ["finish=none", "guide=0"]}.get(choice, [f"finish={choice}"])


__all__ = ["EXIT_INTERRUPTED", "FINISH_CHOICES", "ENV_CACHE_DIR", "CACHE_MIN_COMPILE_S", "catch_early_interrupts",
           "interrupted_early", "compilation_cache_dir", "use_compilation_cache", "run_main", "add_finish_argument",
           "finish_overrides"]
