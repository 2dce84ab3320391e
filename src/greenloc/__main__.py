"""``python -m greenloc``: the command line."""

from greenloc.cli import main

main()
