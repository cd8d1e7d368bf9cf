"""The viewing topics, built from the loop's messages (no ROS import).

``ViewState`` keeps the latest CDR bytes of each loop topic (decoded lazily)
and makes the ``Sample`` a viewer shows at a time t: q, y_r, u, the tracking
error, ϑ(t), p(t), ‖Ŵ1‖, ‖Ŵ2‖.  ``viewing_messages`` turns a sample into the
three viewing topics (docs/LIVE_VIEW.md): ``/viewer/tf`` (world → base, the
arm's plane upright with gravity along −y of the base, → link1 → link2 →
end_point: link2's origin is the elbow p_1 and end_point p_2 of
``core.kinematics``), ``/viewer/scene`` (the links, and the arm at y_r as a
translucent ghost) and ``/viewer/series`` (JSON, ``SERIES_SCHEMA``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from foxglove.messages import (
    Color,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)

from delayed_arm_sim.core.arm_model import delay_signal
from delayed_arm_sim.core.kinematics import forward_kinematics
from delayed_arm_sim.core.signals import ClampedSinusoid, Sinusoid
from delayed_arm_sim.core.timebase import NS_PER_S, ns_to_seconds
from delayed_arm_sim.interface.cdr import read_joint_state, read_joint_trajectory
from delayed_arm_sim.interface.topics import DIAGNOSTICS, EFFORT_COMMAND, JOINT_STATES, REFERENCE

TF_TOPIC = "/viewer/tf"
SCENE_TOPIC = "/viewer/scene"
SERIES_TOPIC = "/viewer/series"
VIEWER_TOPICS = (TF_TOPIC, SCENE_TOPIC, SERIES_TOPIC)

WORLD, BASE, LINK1, LINK2, END_POINT = "world", "base", "link1", "link2", "end_point"

#: The series fields, in the order ``series`` writes them.
SERIES_FIELDS = ("t", "q1", "q2", "y_r1", "y_r2", "u1", "u2", "e1", "e2", "e_norm",
                 "theta1", "theta2", "p1", "p2", "W1_norm", "W2_norm")
SERIES_SCHEMA = {
    "title": "delayed_arm_sim.ViewerSeries",
    "type": "object",
    "description": "What the loop's messages hide, at a viewer's rate: t (simulated s), "
                   "q, y_r (rad), u (N m), e = q - y_r and its norm (rad), the delays "
                   "theta(t) (s), the disturbance p(t), the weight norms, and every "
                   "diagnostic the law publishes (diagnostics, by label).",
    "properties": {**{name: {"type": "number"} for name in SERIES_FIELDS},
                   "diagnostics": {"type": "object", "additionalProperties": {"type": "number"}}},
}

#: 90° about x: the base's x-y plane (the arm's) upright in the world's x-z.
_UPRIGHT = Quaternion(x=math.sqrt(0.5), y=0.0, z=0.0, w=math.sqrt(0.5))
_ARM_COLOR = Color(r=0.15, g=0.45, b=0.85, a=1.0)
_JOINT_COLOR = Color(r=0.1, g=0.1, b=0.1, a=1.0)
_GHOST_COLOR = Color(r=0.95, g=0.55, b=0.1, a=0.35)
LINK_THICKNESS = 0.03          # m
JOINT_DIAMETER = 0.05          # m


@dataclass(frozen=True)
class ArmGeometry:
    """What the viewer needs of the plant: link lengths and the exogenous signals."""

    L_a: float
    L_b: float
    delays: ClampedSinusoid | None       # None: delay term off, ϑ = 0
    disturbance: Sinusoid | None

    @classmethod
    def from_config(cls, config) -> "ArmGeometry":
        """From the plant's ``params.Config``."""
        return cls(float(config.link_length[0]), float(config.link_length[1]),
                   delay_signal(config), Sinusoid.from_config(config.disturbance))

    @classmethod
    def from_bag(cls, bag) -> "ArmGeometry":
        """The arm of the run a bag recorded (its parameter YAML,
        ``delayed_arm_sim/config``), else the paper's."""
        from delayed_arm_sim.bag import CONFIG_METADATA
        from delayed_arm_sim.core.params import (
            experiment_configs, parameter_text_tree, parameter_tree)
        text = bag.metadata.get(CONFIG_METADATA, {}).get("text")
        tree = parameter_text_tree(text, f"{bag.path}: its parameters") if text \
            else parameter_tree()
        return cls.from_config(experiment_configs(tree)[0])

    def exogenous(self, t: float):
        """(ϑ1, ϑ2, p1, p2) at t: docs/MODEL.md's delays (reading 1) and disturbance."""
        th = self.delays.value(t) if self.delays is not None else (0.0, 0.0)
        p = self.disturbance.value(t) if self.disturbance is not None else (0.0, 0.0)
        return (*th, *p)


@dataclass(frozen=True)
class Sample:
    t_ns: int
    q: tuple
    y_r: tuple | None
    u: tuple | None
    W_norm: tuple | None
    exogenous: tuple             # ϑ1, ϑ2, p1, p2
    diagnostics: dict | None = None  # the law's /controller/diagnostics, by label


class ViewState:
    """The latest message of each loop topic, and the sample they make."""

    REFERENCE_KEEP = 16          # /reference chunks kept (the reference runs ahead)

    def __init__(self, geometry: ArmGeometry):
        self.geometry = geometry
        self.latest: dict = {}           # topic -> its latest message (CDR bytes)
        self.references = deque(maxlen=self.REFERENCE_KEEP)   # (data, t_ns), oldest first
        self._decoded_refs: dict = {}    # chunk stamp -> {t_ns: y_r}

    def update(self, topic: str, data: bytes, t_ns: int) -> None:
        """Keep ``data`` as the latest of ``topic`` (cheap: no decoding)."""
        if topic == REFERENCE:
            self.references.append((data, t_ns))
        else:
            self.latest[topic] = data

    def _joint_state(self, topic: str):
        data = self.latest.get(topic)
        return None if data is None else read_joint_state(data)

    def _y_r(self, t_ns: int):
        """y_r(t) from the /reference preview that holds t, if one is kept."""
        for data, stamp in reversed(tuple(self.references)):   # a copy: the loop appends
            if stamp > t_ns:
                continue
            decoded = self._decoded_refs.get(stamp)
            if decoded is None:
                parsed = read_joint_trajectory(data)
                if parsed is None:
                    return None
                decoded = {stamp + off: y for off, y, *_ in parsed[2]}
                cache = self._decoded_refs
                cache[stamp] = decoded
                if len(cache) > 2 * self.REFERENCE_KEEP:
                    del cache[min(cache)]
            return decoded.get(t_ns)
        return None

    def sample(self) -> Sample | None:
        """The sample at the latest /joint_states stamp, or None before the first."""
        state = self._joint_state(JOINT_STATES)
        if state is None or len(state[2]) < 2:
            return None
        t_ns, position = state[0], state[2]
        u = w = diag = None
        effort = self._joint_state(EFFORT_COMMAND)
        if effort is not None and len(effort[4]) >= 2:
            u = tuple(effort[4][:2])
        diagnostics = self._joint_state(DIAGNOSTICS)
        if diagnostics is not None:
            diag = dict(zip(diagnostics[1], diagnostics[2]))
            if {"W1_norm", "W2_norm"} <= set(diag):
                w = (diag["W1_norm"], diag["W2_norm"])
        return Sample(t_ns, tuple(position[:2]), self._y_r(t_ns), u, w,
                      self.geometry.exogenous(ns_to_seconds(t_ns)), diag)


def _stamp(t_ns: int) -> Timestamp:
    sec, nsec = divmod(int(t_ns), NS_PER_S)
    return Timestamp(sec, nsec)


def _about_z(angle: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(angle / 2), w=math.cos(angle / 2))


def frame_transforms(sample: Sample, geometry: ArmGeometry) -> FrameTransforms:
    """world → base → link1 → link2 → end_point at the sample's q."""
    ts = _stamp(sample.t_ns)
    q1, q2 = sample.q
    chain = ((WORLD, BASE, 0.0, _UPRIGHT), (BASE, LINK1, 0.0, _about_z(q1)),
             (LINK1, LINK2, geometry.L_a, _about_z(q2)),
             (LINK2, END_POINT, geometry.L_b, _about_z(0.0)))
    return FrameTransforms(transforms=[
        FrameTransform(timestamp=ts, parent_frame_id=parent, child_frame_id=child,
                       translation=Vector3(x=x, y=0.0, z=0.0), rotation=rotation)
        for parent, child, x, rotation in chain])


def _arm_entity(entity_id, ts, q, geometry, color, joint_color, end_size):
    x1, y1, x2, y2 = forward_kinematics(q[0], q[1], geometry.L_a, geometry.L_b)
    points = [Point3(x=0.0, y=0.0, z=0.0), Point3(x=x1, y=y1, z=0.0),
              Point3(x=x2, y=y2, z=0.0)]
    identity = Pose(position=Vector3(x=0.0, y=0.0, z=0.0),
                    orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))

    def sphere(x, y, size, color):
        return SpherePrimitive(pose=Pose(position=Vector3(x=x, y=y, z=0.0),
                                         orientation=Quaternion(w=1.0)),
                               size=Vector3(x=size, y=size, z=size), color=color)

    return SceneEntity(
        timestamp=ts, frame_id=BASE, id=entity_id,
        lines=[LinePrimitive(pose=identity, thickness=LINK_THICKNESS, points=points,
                             color=color)],
        spheres=[sphere(0.0, 0.0, JOINT_DIAMETER, joint_color),
                 sphere(x1, y1, JOINT_DIAMETER, joint_color),
                 sphere(x2, y2, end_size, joint_color)])


def scene_update(sample: Sample, geometry: ArmGeometry) -> SceneUpdate:
    """The arm at q and, once y_r is known, the ghost arm at y_r."""
    ts = _stamp(sample.t_ns)
    entities = [_arm_entity("arm", ts, sample.q, geometry, _ARM_COLOR, _JOINT_COLOR,
                            JOINT_DIAMETER)]
    if sample.y_r is not None:
        entities.append(_arm_entity("reference", ts, sample.y_r, geometry, _GHOST_COLOR,
                                    _GHOST_COLOR, 1.6 * JOINT_DIAMETER))
    return SceneUpdate(entities=entities)


def series(sample: Sample) -> dict:
    """The scalar series of one sample (fields not yet known are left out)."""
    out = {"t": ns_to_seconds(sample.t_ns), "q1": sample.q[0], "q2": sample.q[1]}
    if sample.y_r is not None:
        e1, e2 = sample.q[0] - sample.y_r[0], sample.q[1] - sample.y_r[1]
        out.update(y_r1=sample.y_r[0], y_r2=sample.y_r[1], e1=e1, e2=e2,
                   e_norm=math.hypot(e1, e2))
    if sample.u is not None:
        out.update(u1=sample.u[0], u2=sample.u[1])
    th1, th2, p1, p2 = sample.exogenous
    out.update(theta1=th1, theta2=th2, p1=p1, p2=p2)
    if sample.W_norm is not None:
        out.update(W1_norm=sample.W_norm[0], W2_norm=sample.W_norm[1])
    if sample.diagnostics:
        out["diagnostics"] = {k: float(v) for k, v in sample.diagnostics.items()}
    return out


def viewing_messages(sample: Sample, geometry: ArmGeometry) -> dict:
    """topic -> message of one sample, for each of VIEWER_TOPICS."""
    return {TF_TOPIC: frame_transforms(sample, geometry),
            SCENE_TOPIC: scene_update(sample, geometry),
            SERIES_TOPIC: series(sample)}
