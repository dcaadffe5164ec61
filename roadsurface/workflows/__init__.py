"""Workflows: the commands' work, chaining the domain packages in the one direction data flows.

simulate or import -> runs on disk -> windows -> models -> evaluation -> report.

* :mod:`.train` - one model from a run folder, saved atomically with its
  normaliser and training record;
* :mod:`.evaluate` - a saved model on a run folder, written as one result
  folder (results.json, predictions.npz, report.md, figures/);
* :mod:`.reproduce` - the whole thesis experiment (Chapter 5);
* :mod:`.cache` - the run cache and ``--quick``'s reduced catalog;
* :mod:`.fitting` - constructing, fitting, saving and loading the models,
  shared by the workflows.

This layer sits above :mod:`roadsurface.evaluation` and
:mod:`roadsurface.models` (which never import it) and below
:mod:`roadsurface.cli`; the import-linter contract in ``pyproject.toml``
keeps it so.
"""
