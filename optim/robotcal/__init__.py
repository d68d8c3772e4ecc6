"""Calibrating a real arm from its measurement files: the measured poses' CSV
(:mod:`.poses_csv`), the arms' nominal models (:mod:`.arms`), the calibration model with its
non-geometric terms (:mod:`.model`), identification with its statistics (:mod:`.identify`),
validation (:mod:`.validate`), the exports a controller reads (:mod:`.export`), the choice of
poses from a measured pool (:mod:`.select`) and the study that joins them (:mod:`.study`)."""
