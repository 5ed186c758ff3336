# The Ch.7 learner as its online studies ran it (docs/studies.md, "Ch.7: the goal placed by
# its colours"): the POSMDP on the natural arena's words, with the goal-evidence state placed
# in the image by the near floor's colours. An overlay: give it after sim.yaml,
#   ros2 run smc_ros learner_node --ros-args --params-file config/sim.yaml \
#       --params-file config/posmdp.yaml
# (the same two files for sim_node and perception_node), or to a study, which takes its
# learner_node learner.* keys:
#   smc-ros experiment ch7-posmdp --params-file config/posmdp.yaml ...
# (make experiments-ch7-colour). The vocabulary is the file smc-ros train-vocabulary makes
# (make results/vocabulary.npz); perception and the learner must be given the same one.
/**/sim_node:
  ros__parameters:
    camera_rate: 10.0           # the studies' frame rate
    world:
      arena: natural

/**/perception_node:
  ros__parameters:
    mode: appearance            # smc/words and smc/floor_colours
    vocabulary: results/vocabulary.npz

/**/learner_node:
  ros__parameters:
    vocabulary: results/vocabulary.npz
    learner:
      model: posmdp
      goal_evidence: override   # a clear-beam frame the beam's reader calls the goal's
      evidence_teacher: approach
      evidence_bearing: 5       # ... split by where in the image the goal is
      evidence_threshold: 0.2
      evidence_localiser: colour  # ... placed by the colours the beam has taught
