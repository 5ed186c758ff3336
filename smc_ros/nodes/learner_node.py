"""Learner node: observations + IR beam -> the online SMDP -> ``cmd_vel`` at a fixed rate.

Each observation on ``smc/observation`` (``smc/words`` for ``learner.model: appearance``)
is paired with the beam reading of its own time
(``smc_ros.models.beam_sync.BeamSync``) and given to the learner
(``smc_ros.models.agent``; the time is the message stamp, so a replay learns what the live
run learned). The chosen motor primitive
is republished on ``cmd_vel`` at ``rate`` Hz; a zero twist goes out when an input is older
than ``input_timeout``, while the goal is held (``goal_pause`` s, then a new episode), and
on shutdown. With ``model_path`` set, every decision epoch is committed to that SQLite
file, and an existing file is opened to continue (or, with another ``goal.*``, to plan for
a new goal).

Also published: ``smc/status`` (``diagnostic_msgs/DiagnosticStatus`` per observation acted on, its
``message`` a one-line summary), ``smc/graph`` (``visualization_msgs/MarkerArray`` at
``graph_rate``) and ``/diagnostics`` at 1 Hz. Malformed inputs are dropped, counted, logged.
"""

from collections import OrderedDict
from dataclasses import dataclass, replace
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2, Range
from visualization_msgs.msg import MarkerArray

from smc_msg_bridge import qos
from smc_msg_bridge.beam import range_to_beam
from smc_msg_bridge.graph import graph_markers, status_message
from smc_msg_bridge.observation import (
    cloud_to_appearance,
    cloud_to_colours,
    cloud_to_observation,
)
from smc_msg_bridge.params import declare_config
from smc_msg_bridge.runner import main_for
from smc_msg_bridge.twist import action_to_twist, zero_twist
from smc_ros.config import spec, validate_fields
from smc_ros.models.agent import WORD_MODELS, LearnerConfig
from smc_ros.models.beam_sync import BeamSync, stamp_problem
from smc_ros.models.distributed import open_learner
from smc_ros.models.experience_graph import layout
from smc_ros.models.exploration import (
    ExplorerConfig,
    HoldRandomPrimitive,
    InputWatchdog,
    StaleGate,
)
from smc_ros.models.planner import Goal
from smc_ros.perception.observation import RAW_COLOUR_CLASSES, stamp_seconds

GRAPH_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


@dataclass(frozen=True)
class LearnerNodeConfig:
    model_path: str = spec('', 'SQLite model file to continue and commit to ("" = none)')
    goal_pause: float = spec(5.0, 'hold still this long after reaching the goal (s)', 0.0,
                             3600.0)
    graph_rate: float = spec(1.0, 'smc/graph publication rate (Hz)', 0.01, 50.0)
    graph_frame: str = spec('odom', 'frame id of the smc/graph markers')
    beam_slop: float = spec(0.2, 'longest wait for the beam reading of an image (s)', 0.0,
                            5.0)
    stamp_tolerance: float = spec(0.5, 'refuse inputs stamped more than this ahead of the '
                                  'node clock (s)', 0.0, 60.0)
    vocabulary: str = spec('', 'vocabulary file (.npz) perception quantises with: needed by '
                           'learner.model posmdp (its Chow-Liu tree) and by appearance with '
                           'learner.t_i < 1')

    def __post_init__(self):
        validate_fields(self)


GRAPH_COMPONENTS = 8       # the most components smc/graph draws
COLOUR_CACHE = 64          # floor-colour messages kept waiting for their words


class LearnerNode(Node):
    def __init__(self, name: str = 'learner_node', **kwargs):
        super().__init__(name, **kwargs)
        self.cfg = declare_config(self, ExplorerConfig)
        self.lcfg = declare_config(self, LearnerConfig, prefix='learner.')
        self.goal = declare_config(self, Goal, prefix='goal.')
        self.ncfg = declare_config(self, LearnerNodeConfig)
        c = self.cfg
        primitives = c.primitives()
        self.store = None
        self.agent = None
        self.policy = None
        if self.lcfg.policy == 'explore':
            self.policy = HoldRandomPrimitive(primitives, c.hold_min, c.hold_max,
                                              self.lcfg.seed)
        else:
            vocabulary = None
            if self.ncfg.vocabulary:
                from smc_ros.perception.appearance import VocabularyFile
                vocabulary = VocabularyFile.load(self.ncfg.vocabulary)
            self.agent, self.store = open_learner(primitives, self.lcfg, self.goal,
                                                  self.ncfg.model_path or None,
                                                  vocabulary=vocabulary)
        self.watchdog = InputWatchdog(('observation', 'ir_bump'), c.input_timeout)
        self.gate = StaleGate(self.watchdog, self.agent)
        self.sync = BeamSync(self.ncfg.beam_slop, max_age=c.input_timeout)
        self.pub = self.create_publisher(Twist, 'cmd_vel', qos.COMMAND)
        self.pub_status = self.create_publisher(DiagnosticStatus, 'smc/status', qos.SENSOR_PUB)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.pub_graph = self.create_publisher(MarkerArray, 'smc/graph', GRAPH_QOS)
        # the appearance models learn on perception's words, the others on its components
        on_words = self.lcfg.model in WORD_MODELS
        self._parse = cloud_to_appearance if on_words else cloud_to_observation
        # learner.evidence_localiser colour: the floor colours of each words message, by
        # stamp (subscribed first, and published first, so they are usually there when
        # the words are); a words message without them takes the reader's column
        self._colours = None
        self.colours_missing = 0
        if getattr(getattr(self.agent, 'graph', None), 'localiser', None) is not None:
            self._colours = OrderedDict()
            self.create_subscription(PointCloud2, 'smc/floor_colours', self._on_colours,
                                     qos.SENSOR_SUB)
        self.create_subscription(PointCloud2, 'smc/words' if on_words else 'smc/observation',
                                 self._on_observation, qos.SENSOR_SUB)
        self.create_subscription(Range, 'ir_bump', self._on_beam, qos.SENSOR_SUB)
        self.create_timer(1.0 / c.rate, self._tick)
        self.create_timer(1.0 / self.ncfg.graph_rate, self._publish_graph)
        self.create_timer(1.0, self._publish_diagnostics)
        if self.store is not None:
            self.create_timer(10.0, self.store.checkpoint)
        self.action = None
        self.dropped = 0
        self.held = 0             # observations not acted on while an input was stale
        self._last_stamp = None
        self.decisions = 0
        self.decision_ms = 0.0
        names = ', '.join(p.name for p in primitives)
        if self.agent is None:
            self.get_logger().info(f'exploring (no model) with [{names}] held '
                                   f'{c.hold_min}-{c.hold_max} s; cmd_vel at {c.rate} Hz')
        else:
            n_states, n_links = self.agent.model_size()
            where = (f'model {self.ncfg.model_path} ({n_states} states, {n_links} '
                     f'links, {self.agent.epochs} epochs)' if self.store else 'no model file')
            self.get_logger().info(f'{self.lcfg.policy} learner ({self.lcfg.model} model), '
                                   f'goal {self.goal.kind}, primitives [{names}], {where}; '
                                   f'cmd_vel at {c.rate} Hz')

    # --- inputs ----------------------------------------------------------------------------

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _drop(self, what, exc):
        self.dropped += 1
        self.get_logger().warning(f'dropped {what} ({self.dropped} so far): {exc}',
                                  throttle_duration_sec=2.0)

    def _stamp_refused(self, what, t, now) -> bool:
        """Drop (counted, logged) an input stamped in the clock's future, or older than
        ``input_timeout``: it would hold the pairing back or feed the model a stale state."""
        problem = stamp_problem(t, now, self.ncfg.stamp_tolerance, self.cfg.input_timeout)
        if problem is not None:
            self._drop(what, problem)
        return problem is not None

    def _on_colours(self, msg: PointCloud2):
        try:
            stamp, colours, classes = cloud_to_colours(msg)
        except ValueError as exc:
            return self._drop('floor colours', exc)
        self._colours[stamp] = colours, classes
        while len(self._colours) > COLOUR_CACHE:
            self._colours.popitem(last=False)

    def _on_observation(self, msg: PointCloud2):
        try:
            obs = self._parse(msg)
        except ValueError as exc:
            return self._drop('observation', exc)
        if self._colours is not None:
            colours, classes = self._colours.pop(obs.stamp, (None, RAW_COLOUR_CLASSES))
            if colours is None:
                self.colours_missing += 1
                self.get_logger().warning(
                    f'no smc/floor_colours for the words stamped {obs.stamp:.3f} '
                    f"({self.colours_missing} so far): the frame takes the reader's column",
                    throttle_duration_sec=5.0)
            else:
                self._check_classes(classes)
            obs = replace(obs, colours=colours, colour_classes=classes)
        now = self._now()
        if self._stamp_refused('observation', obs.stamp, now):
            return
        self.watchdog.seen('observation', now)
        for t, o, beam in self.sync.add_observation(obs.stamp, obs):
            self._decide(t, o, beam)

    def _check_classes(self, classes):
        """Log, as an error, floor colours in other classes than the model's goal colours
        were learned in: the localiser refuses them (counted in ``colours_refused``), and
        the robot places the goal by the reader's column until the settings agree."""
        localiser = self.agent.graph.localiser
        if localiser.refuses(classes):
            learned = localiser.classes
            where = f'the model file {self.ncfg.model_path}' if self.store else 'this run'
            self.get_logger().error(
                f'smc/floor_colours are in the classes {classes}, but {where} learned the '
                f"goal's colours in {learned}: they are refused and the frame takes the "
                f"reader's column; set the perception node's appearance.floor_colour_classes"
                f' and floor_colour_balance back to {learned}, or start a new model_path',
                throttle_duration_sec=10.0)

    def _on_beam(self, msg: Range):
        try:
            broken = range_to_beam(msg)
        except ValueError as exc:
            return self._drop('ir_bump reading', exc)
        now = self._now()
        t = stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
        if self._stamp_refused('ir_bump reading', t, now):
            return
        self.watchdog.seen('ir_bump', now)
        for t_obs, o, beam in self.sync.add_beam(t, broken):
            self._decide(t_obs, o, beam)

    # --- deciding --------------------------------------------------------------------------

    def _decide(self, t, obs, beam):
        if self._hold_still(self._now()):
            self.held += 1            # cmd_vel is zero: nothing the robot does now is learned
            return
        t0 = time.perf_counter()
        if self.agent is None:
            self.action = self.policy.act(t)
        else:
            a = self.agent
            if a.resume_after(t, self.ncfg.goal_pause):
                self.get_logger().info(f'episode {a.episode}: acting again')
            was_at_goal = a.at_goal
            try:
                self.action = a.step(t, obs, beam)
            except ValueError as exc:       # e.g. stamps going backwards: a replay restarted
                a.reset_episode()           # the model is kept; the episode starts afresh
                return self._drop('observation at an impossible time (new episode)', exc)
            if a.at_goal and not was_at_goal:
                self.get_logger().info(f'goal {self.goal.kind} reached ({a.goals_reached} '
                                       f'so far) after {a.epochs} epochs; holding still')
        self.decision_ms = (time.perf_counter() - t0) * 1e3
        self.decisions += 1
        self._last_stamp = t
        self.pub_status.publish(self.status(t))

    def status(self, t=None) -> DiagnosticStatus:
        """The learner's state; ``stamp`` is the observation stamp of ``t`` or, by default,
        of the last decision ('-' before any)."""
        t = self._last_stamp if t is None else t
        fields = {'stamp': f'{t:.3f}' if t is not None else '-',
                  'action': self.action.name if self.action else 'none'}
        a = self.agent
        if a is not None:
            n_states, n_links = a.model_size()
            if hasattr(a, 'components'):        # distributed: the steering component's
                k = a.winner
                s = a.current_state.get(k) if k is not None else None
                value = a.components[k].replan(a.goal, a.cfg).V[s] if s is not None else None
                fields.update(winner=k or '-', components=len(a.components))
            else:
                s = a.current_state
                value = a.values()[s] if s is not None else None
            est = getattr(getattr(a, 'graph', None), 'estimator', None)
            if est is not None and len(est.belief):    # posmdp: the MAP state's belief
                top = np.argsort(est.belief)[::-1][:3]
                # named as the planner's states (goal-evidence states shift the numbering)
                ids = a.graph.view_ids
                fields.update(map_belief=f'{est.belief[est.map_state]:.3f}',
                              belief_top=' '.join(f'{ids[k]}:{est.belief[k]:.3f}'
                                                  for k in top))
            ev = getattr(getattr(a, 'graph', None), 'evidence', None)
            if ev is not None:                          # posmdp goal_evidence: the reader
                fields.update(goal_evidence=f'{ev.p:.3f}', evidence_fits=ev.fits)
                if a.graph.bearing:                     # evidence_bearing: its column
                    fields.update(evidence_column=a.graph.column)
                if self._colours is not None:           # evidence_localiser: colour
                    loc = a.graph.localiser
                    fields.update(colour_breaks=loc.breaks,
                                  colours_missing=self.colours_missing,
                                  colour_classes=loc.classes or '-',
                                  colours_refused=loc.refused)
            fields.update(state=s if s is not None else '-', states=n_states,
                          links=n_links, epochs=a.epochs,
                          value=f'{value:.4f}' if value is not None else '-',
                          goals=a.goals_reached, episode=a.episode)
        fields.update(decision_ms=f'{self.decision_ms:.3f}', dropped=self.dropped,
                      unpaired=self.sync.dropped, held=self.held)
        level = DiagnosticStatus.WARN if self.gate.stale else DiagnosticStatus.OK
        return status_message(f'{self.get_name()}: learner', fields, level)

    def _hold_still(self, now) -> bool:
        """True while an input is stale (``StaleGate``: the epoch in progress is dropped on
        going stale); says so once per change."""
        was = self.gate.stale
        stale, changed = self.gate.check(now)
        if changed and stale:
            self.get_logger().warning(f'inputs stale ({", ".join(stale)}): holding still, '
                                      'the epoch in progress dropped')
            self.action = None
        elif changed and was is not None:
            self.get_logger().info('inputs fresh: acting')
        return bool(stale)

    def _tick(self):
        stale = self._hold_still(self._now())
        if stale or self.action is None or self.action.name == 'stop':
            self.pub.publish(zero_twist())
            return
        self.pub.publish(action_to_twist(self.action))

    def _publish_graph(self):
        a = self.agent
        if a is None or a.model_size()[0] == 0:
            return
        stamp = self.get_clock().now().to_msg()
        if hasattr(a, 'components'):      # each component in its namespace, side by side
            # the categories learner has hundreds: the ones that steered most this episode
            # (the steering one first), at most GRAPH_COMPONENTS, each planned only here
            names = sorted(a.components)
            if len(names) > GRAPH_COMPONENTS:
                names = sorted(names, key=lambda k: (k != a.winner, -a.steered.get(k, 0),
                                                     k))[:GRAPH_COMPONENTS]
            arr = None
            for i, name in enumerate(sorted(names)):
                c = a.components[name]
                pos = layout(c.graph)
                pos[:, 1] += 2.5 * i
                src, _, dst, _, _ = c.graph.links()
                part = graph_markers(pos, c.replan(a.goal, a.cfg).V, src, dst, c.current,
                                     stamp, self.ncfg.graph_frame, ns=name,
                                     clear=arr is None)
                arr = part if arr is None else arr
                if part is not arr:
                    arr.markers += part.markers
            self.pub_graph.publish(arr)
            return
        g = a.graph
        src, _, dst, _, _ = g.links()
        self.pub_graph.publish(graph_markers(layout(g), a.values(), src, dst,
                                             a.current_state, stamp, self.ncfg.graph_frame))

    def _publish_diagnostics(self):
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [self.status()]
        self.pub_diag.publish(arr)

    def on_shutdown(self):
        """Stop the robot: a zero twist, waited for until the subscribers (reliable, as
        the base's driver is) have it, at most 0.5 s."""
        self.action = None
        self.pub.publish(zero_twist())
        self.pub.wait_for_all_acked(Duration(seconds=0.5))
        self.get_logger().info('stopping: zero twist sent on cmd_vel')

    def destroy_node(self):
        if self.store is not None:
            self.store.close()
            self.store = None
        return super().destroy_node()


main = main_for(LearnerNode)

if __name__ == '__main__':
    main()
