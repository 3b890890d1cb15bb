"""``python -m contactlab`` runs the command line."""

from contactlab.cli import main

raise SystemExit(main())
