"""The command line's one entry point, :func:`main`: ``python -m wingwatch`` and the installed ``wingwatch``
script (pyproject.toml ``[project.scripts]``) both call it."""

import sys

from wingwatch.interrupts import NOT_STARTED


def main() -> None:
    """Run the ``wingwatch`` command line on ``sys.argv`` and exit with its code.

    The command line (typer, rich, pydantic: a second or more on a busy
    machine) is imported here, inside the Ctrl-C handling: a Ctrl-C during
    that import, when no command has begun, prints the one line
    ``interrupted before the command started: nothing was written`` and
    exits with code 130, as one while the arguments are parsed does. The
    script once imported the command line itself, before any of this, and
    printed a traceback.
    """
    try:
        from wingwatch.cli import app
    except KeyboardInterrupt:
        sys.stderr.write(f"interrupted{NOT_STARTED}\n")
        sys.exit(130)
    app()


if __name__ == "__main__":
    main()
