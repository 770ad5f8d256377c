"""One module per command family; :mod:`study.cli` adds them to the ``study`` group."""
