"""``python -m lmrace`` runs the command line (:mod:`lmrace.entry`)."""

from lmrace.entry import main

main()
