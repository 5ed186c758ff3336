"""The thesis's studies in simulation, and the front-end work around them (may import all below).

Modules: ``protocol`` (what a study, a job, a stage and a run are, and how a run is scored:
one definition for both paths), ``fast_path`` (world and agent in lock-step in one process),
``ros_path`` (through the sim, perception and learner nodes), ``runner`` (jobs on a local
process pool, a Dask cluster, or the ROS path), ``summary`` (runs.csv, summary.json and the
thesis's criteria), ``plots`` (learning curves, learned graphs), ``demo`` (the one-process
ROS loop with its run directory; ``demo_plots`` its figures), ``vocabulary`` (a vocabulary
trained on views of the simulated natural arena).
"""
