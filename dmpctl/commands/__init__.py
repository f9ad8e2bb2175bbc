"""The ``dmpctl`` commands, one module per group of stages; importing this package registers them on the
group in :mod:`dmpctl.cli`.

* :mod:`~dmpctl.commands.learn`: convert, fit, generate;
* :mod:`~dmpctl.commands.run`: record, execute, evaluate;
* :mod:`~dmpctl.commands.sweep`: sweep (the study over many simulated robots and teachers);
* :mod:`~dmpctl.commands.options`: the options and parsers they share.
"""

from dmpctl.commands import learn, run, sweep  # noqa: F401
