"""``python -m flexprod``: the command line, as the ``flexprod`` script runs it."""

from flexprod.cli import main

if __name__ == "__main__":
    main()
