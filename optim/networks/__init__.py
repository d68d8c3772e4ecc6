"""Metrology networks: stations of theodolites, total stations and laser trackers observing
targets, with scale bars, adjusted by least squares, pre-analysed, and tested for blunders.

* :mod:`.model`: the network as plain data (stations, targets, observations, scale bars,
  datum);
* :mod:`.layout`: where each unknown sits, and the observations linearized (AD);
* :mod:`.normals`: the block-arrow normal equations, solved and inverted by blocks;
* :mod:`.datum`: the datum defect, named, and a free network's inner constraints;
* :mod:`.adjustment`: Gauss-Newton / Levenberg-Marquardt, and the pre-analysis;
* :mod:`.reliability`: redundancy numbers, w-tests, MDB, external reliability, global test;
* :mod:`.snooping`: data snooping and variance components by group.
"""
