"""The learned graph -> visualization_msgs/MarkerArray, and learner status messages.

Markers (all in ``frame_id``, lifetime 0): a DELETEALL first, then ``states`` (one
SPHERE_LIST, coloured by value from blue (low) to yellow (high)), ``links`` (one LINE_LIST,
grey, self-links left out), and ``current`` (a red sphere on the current state, with a text
label). Positions come from ``smc_ros.models.experience_graph.layout``.
"""

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
import numpy as np
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray


def _value_colour(t: float) -> ColorRGBA:
    t = float(np.clip(t, 0.0, 1.0))
    return ColorRGBA(r=t, g=0.2 + 0.7 * t, b=1.0 - t, a=1.0)


def graph_markers(positions, values, src, dst, current, stamp, frame_id, ns='',
                  clear=True) -> MarkerArray:
    """One graph as markers in namespaces ``states``, ``links``, ``current`` (each under
    ``ns/`` when given: the distributed model draws every component's graph in its own);
    ``clear`` starts the array with a DELETEALL."""
    arr = MarkerArray()
    if clear:
        arr.markers.append(Marker(action=Marker.DELETEALL))
    prefix = f'{ns}/' if ns else ''
    pts = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in positions]
    vals = np.asarray(values, float)
    lo, hi = (float(vals.min()), float(vals.max())) if len(vals) else (0.0, 1.0)
    span = hi - lo if hi > lo else 1.0

    def marker(name, kind, scale):
        m = Marker(ns=prefix + name, id=0, type=kind, action=Marker.ADD)
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = scale
        return m

    states = marker('states', Marker.SPHERE_LIST, 0.04)
    states.points = pts
    states.colors = [_value_colour((v - lo) / span) for v in vals]
    arr.markers.append(states)
    links = marker('links', Marker.LINE_LIST, 0.005)
    links.color = ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.6)
    for s, d in zip(src, dst):
        if s != d:
            links.points += [pts[int(s)], pts[int(d)]]
    arr.markers.append(links)
    if current is not None and 0 <= current < len(pts):
        cur = marker('current', Marker.SPHERE, 0.08)
        cur.pose.position = pts[current]
        cur.color = ColorRGBA(r=1.0, g=0.1, b=0.1, a=1.0)
        label = marker('current', Marker.TEXT_VIEW_FACING, 0.06)
        label.id = 1
        label.pose.position = Point(x=pts[current].x, y=pts[current].y,
                                    z=pts[current].z + 0.1)
        label.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
        label.text = f's{current} V={vals[current]:.3f}' if len(vals) else f's{current}'
        arr.markers += [cur, label]
    return arr


def status_message(name: str, fields: dict, level=DiagnosticStatus.OK) -> DiagnosticStatus:
    """A DiagnosticStatus whose ``message`` is the one-line summary of ``fields``."""
    msg = DiagnosticStatus(name=name, hardware_id='smc_ros', level=level)
    msg.message = ' | '.join(f'{k} {v}' for k, v in fields.items())
    msg.values = [KeyValue(key=str(k), value=str(v)) for k, v in fields.items()]
    return msg
