"""The ``photofit`` command line (installed as the ``photofit_cli`` package)."""
