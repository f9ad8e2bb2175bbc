"""The ``dmpctl`` commands, one module per group of stages; importing a module registers its commands on the
group in :mod:`~dmpctl.commands.group`, which imports the module of a command when it is used
(``group.COMMAND_MODULES``).

* :mod:`~dmpctl.commands.learn`: convert, fit, generate;
* :mod:`~dmpctl.commands.run`: record, execute, evaluate;
* :mod:`~dmpctl.commands.sweep`: sweep (the study over many simulated robots and teachers);
* :mod:`~dmpctl.commands.options`: the options and parsers they share;
* :mod:`~dmpctl.commands.group`: the click group, its one-line errors and the summary printer.
"""
