"""Gasket design optimiser: ``python -m optimize --help``.

``loop`` holds the screen, the optax step and the hard-mode finish, ``store`` the run
folder (checkpoints and results), ``cli`` the command.
"""
