"""Where work is kept and run: the SQLite job store (:mod:`.store`), the dispatcher that
claims items (:mod:`.dispatcher`), the executors and their worker processes
(:mod:`.executors`, :mod:`.worker`, :mod:`.worker_process`), batch files (:mod:`.batch`),
the reaping of what a dead process left (:mod:`.orphan`), JSON lines (:mod:`.lines`) and
the solvers' warm-up (:mod:`.warm`)."""
