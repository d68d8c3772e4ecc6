"""The calibration studies: a robot's parameters identified from measured tool points
(:mod:`.identification`), the poses that identify them best (:mod:`.pose_design`), the
joints' true angles behind the controller's readings (:mod:`.joint_correction`), with the
identifiability report they share (:mod:`.report`) and the reading of their requests
(:mod:`.inputs`).  Consumers of the identification algorithms, above the studies.
"""
