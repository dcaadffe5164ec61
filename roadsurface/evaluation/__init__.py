"""Evaluation: metrics, scoring, the thesis's reference figures, results files and reports.

Owns everything downstream of a trained model:

* :mod:`.metrics` - accuracy, confusion matrices, per-run scores (Table 5.9),
  accuracy without the two "drastically different" maneuvers (Table 5.10);
* :mod:`.reference` - the thesis's figures (Tables 5.9, 5.10 and the per-run
  text of Section 5.2 / 5.3), loaded from ``roadsurface/data/reference``;
* :mod:`.results` - the ``results.json`` schema, its builder and atomic writer;
* :mod:`.report` - the Markdown report and its PNG figures (Tables 5.9 and
  5.10 beside the thesis, confusion matrices, one pie chart per test run and
  model as Figures 5.5-5.28, the measurement plots of Appendix B, per-run
  accuracy bars);
* :mod:`.scoring` - a fitted model on windows: batched and single-query
  predictions, their timings, the order of the runs;
* :mod:`.machine` - the CPU and core count that every timing is stated with.

Data flows one way: this package imports ``roadsurface.data`` and
``roadsurface.models``; the workflows (:mod:`roadsurface.workflows`:
``train``, ``evaluate``, ``reproduce``) chain it with the simulator, and
nothing upstream imports it.
"""
