"""The learned models: observation + IR beam -> state -> plan -> motor primitive.

Core code: no rclpy, no message package, no ``smc_msg_bridge``, no ``smc_sim``
(``tests/test_layers.py`` holds every module to it).

Modules: ``actions`` (motor primitives), ``beam_sync`` (each observation paired with the
beam at its own stamp), ``experience_graph`` (states with prototypes, links with n and mean
tau: the SMDP of Ch.4), ``planner`` (goals and semi-Markov value iteration; ``_planner.c`` its
sweeps), ``agent`` (the online learners: the SMDP agent and the Q-learning and random
baselines), ``exploration`` (model-free held random primitives, the input watchdog, the
primitive configuration), ``model_store`` (the SQLite file a model lives in),
``distributed`` (Ch.5: one SMDP per colour component, arbitration, bootstrapping, the
combinatorial baseline, affordances).

The thesis's later models have their homes here: appearance states (Ch.6,
``appearance_states``), the partially observable SMDP with FAB-MAP (Ch.7, ``posmdp``).
"""
