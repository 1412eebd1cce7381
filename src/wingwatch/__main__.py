"""Allow ``python -m wingwatch``."""

from wingwatch.cli import main

main()
