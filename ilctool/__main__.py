"""``python -m ilctool`` runs the command line."""

from ilctool.cli.main import main

if __name__ == "__main__":
    main()
