"""roadsurface: road surface and grip estimation from production-car sensors.

Data flows one way through the sub-packages:

* :mod:`roadsurface.simulator` - an open vehicle simulator (replaces CarSim)
  that drives the maneuvers of Appendix A and writes runs;
* :mod:`roadsurface.data` - channels, surfaces, the run format, CSV import,
  scenario catalogs and the thesis's windowing protocol;
* :mod:`roadsurface.models` - K-NN, Nadaraya-Watson and LSTM estimators;
* :mod:`roadsurface.evaluation` - metrics, the thesis comparison and reports;
* :mod:`roadsurface.pendulum` - the inverted-pendulum friction study.
"""

__version__ = "0.1.0"
