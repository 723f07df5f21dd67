"""Studies: resumable sweeps (local cores or a Dask cluster), the beam and paper studies, and the
comparison of aiming methods. The ``catapult`` command (:mod:`catapult_cli`) is a thin layer
over them."""
