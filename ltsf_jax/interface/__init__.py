"""Floor 5, what users touch: the ``ltsf`` command line and the matplotlib figures."""
