"""Developer tools of this repository (not part of the installed package): the generators of the
committed files that are made from the code (``python -m tools.generate``)."""
