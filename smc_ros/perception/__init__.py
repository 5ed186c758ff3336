"""Perception: camera image -> observation (the first arrow of the loop; ``docs/architecture.md``).

Core code: no rclpy, no message package, no ``smc_msg_bridge``, no ``smc_sim``
(``tests/test_layers.py`` holds every module to it).

Modules: ``observation`` (the plain types that cross to the learner, and stamp
conversion), ``colour`` (colour components, Ch.4/5), ``appearance`` (MSER regions with ORB
descriptors quantised into words, Ch.6/7, and vocabulary training from given images),
``bag_of_words`` (vocabularies, nearest-word quantisation, the inverted-file index),
``fabmap`` (Chow-Liu tree, FAB-MAP likelihoods and the new-place term), and ``_bow.c``,
their hot loops in C, held equal to numpy references by the tests. The feature-location
FAB-MAP of Ch.7 belongs beside ``fabmap``.
"""
