"""``python -m vidforecast``: the command line."""

from vidforecast.cli.app import main

if __name__ == "__main__":
    main()
