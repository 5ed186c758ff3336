"""Learning from a recorded bag without a ROS graph: ``smc-ros bag learn BAG --model FILE``.

The bag's camera images and IR readings are read straight from the file (no topics, no
clock), perceived as the perception node perceives them, paired as the learner node pairs
them (``BeamSync``: each image with the beam reading of its own stamp), and given to the
learner ``learner.model`` names with the node's parameters from a parameter file, every
epoch committed to the model file. It is what replaying the bag into the perception and
learner nodes teaches (``tests/msg_bridge/test_bag.py`` holds the two model files equal),
as fast as the CPU goes.
"""

def learn_from_bag(bag, model_path, params_file, image_topic='/camera/image_raw',
                   beam_topic='/ir_bump', log=print) -> dict:
    """Learn from ``bag`` into ``model_path``; returns counts of what was read and learned."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Image, Range

    from smc_msg_bridge.bag import BagError, read
    from smc_msg_bridge.beam import range_to_beam
    from smc_msg_bridge.image import image_to_rgb

    from ..config import from_params, load_node_params
    from ..models.agent import LearnerConfig
    from ..models.beam_sync import BeamSync
    from ..models.distributed import open_learner
    from ..models.exploration import ExplorerConfig
    from ..models.planner import Goal
    from ..nodes.learner_node import LearnerNodeConfig
    from ..perception.colour import ColourConfig, find_components
    from ..perception.observation import stamp_seconds

    lp = load_node_params(params_file, 'learner_node')
    pp = load_node_params(params_file, 'perception_node')
    explorer = from_params(ExplorerConfig, lp)
    lcfg = from_params(LearnerConfig, lp, 'learner.')
    if lcfg.policy == 'explore':
        raise BagError('learner.policy explore learns nothing; use smdp (the default)')
    goal = from_params(Goal, lp, 'goal.')
    ncfg = from_params(LearnerNodeConfig, lp)
    colour = from_params(ColourConfig, pp, 'colour.')
    sync = BeamSync(ncfg.beam_slop, max_age=explorer.input_timeout)
    agent, store = open_learner(explorer.primitives(), lcfg, goal, model_path)
    counts = {'images': 0, 'beam_readings': 0, 'dropped': 0, 'decisions': 0}

    def decide(t, obs, beam):
        agent.resume_after(t, ncfg.goal_pause)
        try:
            agent.step(t, obs, beam)
        except ValueError:               # as the node: stamps going backwards, a new episode
            agent.reset_episode()
            counts['dropped'] += 1
            return
        counts['decisions'] += 1
    try:
        for topic, _, _, data in read(bag, [image_topic, beam_topic]):
            try:
                if topic == beam_topic:
                    msg = deserialize_message(data, Range)
                    t = stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
                    ready = sync.add_beam(t, range_to_beam(msg))
                    counts['beam_readings'] += 1
                else:
                    msg = deserialize_message(data, Image)
                    t = stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
                    ready = sync.add_observation(t, find_components(image_to_rgb(msg),
                                                                    colour, t))
                    counts['images'] += 1
            except ValueError as exc:
                counts['dropped'] += 1
                log(f'dropped a {topic} message: {exc}')
                continue
            for t_obs, obs, beam in ready:
                decide(t_obs, obs, beam)
    finally:
        if store is not None:
            store.checkpoint()
            store.close()
    states, links = agent.model_size()
    counts.update(epochs=agent.epochs, states=states, links=links,
                  goals_reached=agent.goals_reached, unpaired=sync.dropped)
    return counts
