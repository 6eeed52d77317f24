"""Floor 6, what users touch: the ``ltsf`` command line and the matplotlib figures."""
