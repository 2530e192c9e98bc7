"""The ``refrig`` command line: :mod:`~refrig.cli.main` (the program and its registry of
commands) and one module per command group (:mod:`~refrig.cli.run`: simulate and benchmark,
:mod:`~refrig.cli.plant`, :mod:`~refrig.cli.tune`,
:mod:`~refrig.cli.scenario`,
:mod:`~refrig.cli.identify`, :mod:`~refrig.cli.tune`, :mod:`~refrig.cli.data`)."""

from refrig.cli.main import main

__all__ = ["main"]
