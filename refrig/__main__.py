"""``python -m refrig``: the same command line as the ``refrig`` console script."""

import sys

if __name__ == "__main__":
    try:
        from refrig.cli.main import main
    except KeyboardInterrupt:  # Ctrl-C while the command line is still being imported
        print("refrig: interrupted (Ctrl-C); nothing written", file=sys.stderr)
        sys.exit(130)
    sys.exit(main())
