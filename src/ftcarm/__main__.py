"""The ``ftcarm`` command: ``python -m ftcarm`` and the ``ftcarm`` console script.

An entry that handles Ctrl-C before it imports anything: :mod:`ftcarm.cli` (and what
its commands import, NumPy and Numba among them) is imported inside :func:`main`, so a
Ctrl-C at any moment of the start-up prints ``ftcarm: interrupted`` and exits 130, not
a traceback. Only the interpreter's own start-up (``site`` and the environment's
``.pth`` files) comes before this module and is beyond its reach.
"""

import sys

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it (ftcarm.cli.EXIT_INTERRUPTED)


def main() -> int:
    """Run the command line (:func:`ftcarm.cli.main`) and return its exit status."""
    try:
        from ftcarm.cli import main as cli_main
    except (KeyboardInterrupt, RuntimeError) as exc:
        from ftcarm.interrupt import is_interrupt  # light: imports nothing heavy

        if not is_interrupt(exc):  # a Ctrl-C wrapped by Python in a RuntimeError is one
            raise
        print("ftcarm: interrupted", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
