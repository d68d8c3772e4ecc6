"""Measurement models: what each instrument observes and how well.

* :mod:`~optim.instruments.resolutions`: an instrument's resolutions (theodolite circles,
  reference lengths, encoders, loads, dial gauges) and how a resolution is read as a
  standard uncertainty and a worst-case bound;
* :mod:`~optim.instruments.theodolite_pair`: two theodolites on a baseline, what they read
  of a point and the point triangulated from those readings (thesis A.2).
"""

from caldoe.optim.instruments.resolutions import READING_KINDS, Instrument, ObservationSpec

__all__ = ["READING_KINDS", "Instrument", "ObservationSpec"]
