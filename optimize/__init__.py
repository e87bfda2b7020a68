"""Gasket design optimiser: ``python -m optimize --help``.

``loop`` holds the optax step and the integer rounding, ``store`` the run
folder (checkpoints and results), ``cli`` the command.
"""
