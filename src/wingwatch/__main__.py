"""Allow ``python -m wingwatch``."""

import sys

try:
    from wingwatch.cli import main
except KeyboardInterrupt:  # Ctrl-C while the command line is imported: no command has begun
    sys.stderr.write("interrupted before the command started: nothing was written\n")  # cli.NOT_STARTED
    sys.exit(130)

main()
