"""The planted benchmark's corpus (bench/quality.py): another character, recorded another way.

Nothing is shared with the default demo but the machinery: another skeleton, rotation order, frame rate,
layout, trigger words, gestures and filler words.

Rig. 62 joints with Talking With Hands / GENEA 2022 names (``b_`` prefix; the built-in ``twh`` joint map
picks the 15 canonical joints; the rig, like TWH, has one neck joint, so Neck1 is missing and stays the
identity): spine, neck, head, jaw and eyes, shoulders, arms with twist joints in the chain
(b_r_arm -> b_r_arm_twist -> b_r_forearm -> b_r_wrist_twist -> b_r_wrist), five fingers of three or four
joints per hand, legs. Every joint has ``Xrotation Yrotation Zrotation`` (R = Rx @ Ry @ Rz), the root
``b_root`` also ``Xposition Yposition Zposition`` first; poses are (x, y, z) in degrees. The skeleton's
zero pose has the arms hanging straight down (offsets along -Y, not a T-pose), so an arm raised forward is
a rotation about X, raised sideways one about Z, and the middle angle (Y) is the twist about the bone,
small in every key pose (the gimbal lock is at Y = +-90). Y is up, the character faces +Z, its left side
is at +X; under the x-reflection a left joint's angles are its right twin's with y and z negated.

Planted gestures, 1.1-1.6 s, all longer than one 20-frame chunk at 20 fps:
halt ("stop", right palm pushed forward at shoulder height), shake ("no", head shaken side to side),
expand ("huge", both arms swept up and out into a wide V), press ("below", both palms pressed down in
front), wave ("hello", right hand raised beside the head, waving).

Spontaneous movements: settle (straighten up, shoulders back), touch (right hand to the mouth), scratch
(left hand raised to scratch the side of the head).

Base motion is livelier than the default demo's: larger speaker differences and posture drift, beat
habits that vary more between clips, more spontaneous movements.

Layout: GENEA 2022 (bvh/*.bvh, tsv/*.tsv with "start<TAB>end<TAB>word" lines, lower case, no marks).
"""
from __future__ import annotations

from g2v.demo.animate import BaseMotion
from g2v.demo.gestures import Gesture, Pose
from g2v.demo.grammar import Lexicon
from g2v.demo.rig import Rig, RigJoint, mirrored
from g2v.demo.spec import CorpusSpec
from g2v.demo.timeline import Speech
from g2v.motion.skeleton import JOINT_MAPS

ROOT = "b_root"


def _hand(side: str) -> list[RigJoint]:
    """The fingers of one hand, hanging down from the wrist (x mirrored for the left hand by the caller)."""
    w = f"b_{side}_wrist"
    out = [RigJoint(f"b_{side}_thumb0", w, (1.5, -2.0, 2.0)),
           RigJoint(f"b_{side}_thumb1", f"b_{side}_thumb0", (0.5, -2.5, 1.5)),
           RigJoint(f"b_{side}_thumb2", f"b_{side}_thumb1", (0.0, -2.5, 1.0)),
           RigJoint(f"b_{side}_thumb3", f"b_{side}_thumb2", (0.0, -2.0, 0.5), end_site=(0.0, -1.5, 0.3))]
    for finger, x, lengths in (("index", 2.0, (4.0, 2.5, 2.0)), ("middle", 0.5, (4.5, 3.0, 2.2)),
                               ("ring", -1.0, (4.2, 2.8, 2.0)), ("pinky", -2.5, (3.5, 2.0, 1.6))):
        parent = w
        for k, length in enumerate(lengths, start=1):
            name = f"b_{side}_{finger}{k}"
            first = k == 1
            out.append(RigJoint(name, parent, (x if first else 0.0, -(8.0 if first else lengths[k - 2]), 0.0),
                                end_site=(0.0, -length, 0.0) if k == len(lengths) else None))
            parent = name
    return out


def _joints() -> tuple[RigJoint, ...]:
    """All joints in BVH hierarchy order (depth first)."""
    centre = [
        RigJoint(ROOT, None, (0.0, 0.0, 0.0)),
        RigJoint("b_spine0", ROOT, (0.0, 6.0, -1.0)),
        RigJoint("b_spine1", "b_spine0", (0.0, 9.0, 0.0)),
        RigJoint("b_spine2", "b_spine1", (0.0, 9.0, 0.5)),
        RigJoint("b_spine3", "b_spine2", (0.0, 10.0, 0.5)),
        RigJoint("b_neck0", "b_spine3", (0.0, 14.0, -1.0)),
        RigJoint("b_head", "b_neck0", (0.0, 9.0, 1.0)),
        RigJoint("b_jaw", "b_head", (0.0, -1.0, 4.0), end_site=(0.0, -4.0, 5.0)),
    ]
    right_eye = [RigJoint("b_r_eye", "b_head", (-3.2, 5.0, 8.0), end_site=(0.0, 0.0, 2.0))]
    head_top = [RigJoint("b_head_null", "b_head", (0.0, 17.0, 0.0), end_site=(0.0, 1.0, 0.0))]
    right_arm = [
        RigJoint("b_r_shoulder", "b_spine3", (-3.0, 10.0, 0.0)),
        RigJoint("b_r_arm", "b_r_shoulder", (-15.0, 0.0, 0.0)),
        RigJoint("b_r_arm_twist", "b_r_arm", (0.0, -14.0, 0.0)),
        RigJoint("b_r_forearm", "b_r_arm_twist", (0.0, -14.5, 0.0)),
        RigJoint("b_r_wrist_twist", "b_r_forearm", (0.0, -12.5, 0.0)),
        RigJoint("b_r_wrist", "b_r_wrist_twist", (0.0, -12.5, 0.0)),
    ] + _hand("r")
    right_leg = [
        RigJoint("b_r_upleg", ROOT, (-9.5, -2.0, 0.0)),
        RigJoint("b_r_leg", "b_r_upleg", (0.0, -44.0, 0.0)),
        RigJoint("b_r_foot", "b_r_leg", (0.0, -43.0, -1.0)),
        RigJoint("b_r_toe", "b_r_foot", (0.0, -6.0, 12.0), end_site=(0.0, 0.0, 5.0)),
    ]

    def both(joints: list[RigJoint]) -> list[RigJoint]:
        return joints + mirrored(joints, "b_r_", "b_l_")

    return tuple(centre + both(right_eye) + head_top + both(right_arm) + both(right_leg))


RIG = Rig(
    "studio", _joints(), "XYZ",
    rest={
        # Arms hang a little out from the body with the elbows slightly bent forward; fingers curled.
        "b_r_arm": (0.0, 0.0, -6.0),
        "b_r_forearm": (-14.0, 0.0, 0.0),
        "b_r_wrist": (-4.0, 0.0, 3.0),
        **{f"b_r_{f}{k}": (-10.0 - 4.0 * k, 0.0, 0.0) for f in ("index", "middle", "ring", "pinky")
           for k in (1, 2, 3)},
        "b_r_thumb1": (-10.0, 0.0, 5.0),
        "b_neck0": (4.0, 0.0, 0.0),
        "b_head": (-4.0, 0.0, 0.0),
    },
    canonical=JOINT_MAPS["twh"], joint_map="twh", right="b_r_", left="b_l_", hips_height=95.0)


def _flat_fingers(pose: dict) -> dict:
    """Fingers straightened (an open hand)."""
    return {**pose, **{f"b_r_{f}{k}": (0.0, 0.0, 0.0) for f in ("index", "middle", "ring", "pinky")
                       for k in (1, 2, 3)}}


def _halt() -> Gesture:
    push = _flat_fingers({"b_r_arm": (-78.0, 0.0, 8.0), "b_r_forearm": (-12.0, 0.0, 0.0),
                          "b_r_wrist": (-65.0, 0.0, 0.0), "b_spine3": (4.0, -6.0, 0.0)})
    return Gesture("halt", "right arm pushed forward at shoulder height, palm facing out, upper body leaning in",
                   1.1, ((0.3, push), (0.72, push)))


def _shake() -> Gesture:
    def turn(deg: float) -> Pose:
        return {"b_neck0": (4.0, 0.4 * deg, 0.0), "b_head": (-4.0, 0.6 * deg, 0.0)}
    return Gesture("shake", "head shaken side to side: left, right, left", 1.3,
                   ((0.22, turn(55.0)), (0.5, turn(-55.0)), (0.78, turn(35.0))))


def _expand() -> Gesture:
    out = _flat_fingers({"b_r_arm": (-35.0, 0.0, -80.0), "b_r_forearm": (-10.0, 0.0, 0.0),
                         "b_r_wrist": (0.0, 0.0, 0.0)})
    up = _flat_fingers({"b_r_arm": (-10.0, 0.0, -135.0), "b_r_forearm": (0.0, 0.0, -10.0),
                        "b_r_wrist": (0.0, 0.0, -15.0), "b_head": (-12.0, 0.0, 0.0), "b_spine3": (-5.0, 0.0, 0.0)})
    return Gesture("expand", "both arms swept up and out into a wide V above the shoulders, head up", 1.6,
                   ((0.3, out), (0.65, up)), two_handed=True)


def _press() -> Gesture:
    level = _flat_fingers({"b_r_arm": (-30.0, 0.0, 4.0), "b_r_forearm": (-65.0, 0.0, 0.0),
                           "b_r_wrist": (5.0, 0.0, 0.0), "b_spine3": (6.0, 0.0, 0.0)})
    down = _flat_fingers({"b_r_arm": (-20.0, 0.0, 4.0), "b_r_forearm": (-50.0, 0.0, 0.0),
                          "b_r_wrist": (-20.0, 0.0, 0.0), "b_spine3": (10.0, 0.0, 0.0), "b_head": (10.0, 0.0, 0.0)})
    return Gesture("press", "both palms held flat in front and pressed down, leaning forward", 1.2,
                   ((0.35, level), (0.7, down)), two_handed=True)


def _wave() -> Gesture:
    def hand(sway: float) -> Pose:
        return _flat_fingers({"b_r_arm": (-20.0, 0.0, -75.0), "b_r_forearm": (0.0, 10.0, -85.0 + 0.5 * sway),
                              "b_r_wrist": (0.0, 0.0, sway), "b_head": (0.0, -8.0, 5.0)})
    return Gesture("wave", "right hand raised beside the head, waving", 1.5,
                   ((0.25, hand(25.0)), (0.42, hand(-25.0)), (0.58, hand(25.0)), (0.75, hand(-20.0))))


GESTURES = {g.name: g for g in (_halt(), _shake(), _expand(), _press(), _wave())}


def _left(pose: Pose) -> Pose:
    """A pose written for the right arm, performed by the left one."""
    return {RIG.twin(n): tuple(RIG.mirror_angles(a)) for n, a in pose.items()}


def _spontaneous() -> tuple[Gesture, ...]:
    settle: Pose = {"b_spine1": (-3.0, 0.0, 0.0), "b_spine2": (-3.0, 0.0, 0.0), "b_spine3": (-3.0, 0.0, 0.0),
                    "b_r_shoulder": (0.0, 8.0, -6.0), "b_head": (-8.0, 0.0, 0.0)}
    mouth: Pose = {"b_r_arm": (-50.0, 30.0, 0.0), "b_r_forearm": (-135.0, 0.0, 0.0),
                   "b_r_wrist": (-10.0, 0.0, 0.0), "b_head": (6.0, 0.0, 0.0)}
    crown: Pose = {"b_r_arm": (-40.0, 0.0, -125.0), "b_r_forearm": (-100.0, 0.0, -20.0),
                   "b_r_wrist": (-20.0, 0.0, 0.0), "b_head": (8.0, 0.0, -6.0)}
    return (
        Gesture("settle", "straightens up, shoulders drawn back, chin up", 1.5,
                ((0.4, settle), (0.7, settle)), two_handed=True),
        Gesture("touch", "right hand brought to the mouth", 1.4, ((0.35, mouth), (0.7, mouth))),
        Gesture("scratch", "left hand raised to scratch the side of the head", 1.8,
                ((0.35, _left(crown)), (0.72, _left(crown)))),
    )


def _posture() -> dict:
    """Postural synergies (pattern per degree, size in degrees): larger than the default demo's."""
    one_arm: Pose = {"b_r_arm": (-0.6, 0.0, -0.6), "b_r_forearm": (-1.0, 0.0, 0.0)}
    return {
        "slouch": ({"b_spine1": (1.0, 0.0, 0.0), "b_spine2": (1.0, 0.0, 0.0), "b_spine3": (1.0, 0.0, 0.0),
                    "b_neck0": (-1.0, 0.0, 0.0), "b_head": (-1.0, 0.0, 0.0)}, 2.5),
        "lean": ({"b_spine0": (0.0, 0.0, 1.0), "b_spine1": (0.0, 0.0, 0.5), "b_neck0": (0.0, 0.0, -0.8),
                  "b_head": (0.0, 0.0, -0.5)}, 2.0),
        "turn": ({"b_spine2": (0.0, 0.7, 0.0), "b_spine3": (0.0, 0.7, 0.0), "b_neck0": (0.0, -0.5, 0.0),
                  "b_head": (0.0, -0.8, 0.0)}, 2.0),
        "head_pitch": ({"b_neck0": (0.5, 0.0, 0.0), "b_head": (1.0, 0.0, 0.0)}, 3.0),
        "head_yaw": ({"b_neck0": (0.0, 0.5, 0.0), "b_head": (0.0, 1.0, 0.0)}, 2.5),
        "head_roll": ({"b_head": (0.0, 0.0, 1.0)}, 2.5),
        "shoulders": (RIG.with_left_side({"b_r_shoulder": (0.0, 0.0, -1.0)}), 2.5),   # both up or down
        "arms_out": (RIG.with_left_side({"b_r_arm": (0.0, 0.0, -1.0)}), 4.0),
        "arms_forward": (RIG.with_left_side({"b_r_arm": (-1.0, 0.0, 0.0)}), 4.0),
        "elbows": (RIG.with_left_side({"b_r_forearm": (-1.0, 0.0, 0.0), "b_r_wrist": (-0.3, 0.0, 0.0)}), 5.0),
        "wrists": (RIG.with_left_side({"b_r_wrist": (-1.0, 0.0, 0.5)}), 4.0),
        "right_arm": (one_arm, 4.0),
        "left_arm": (_left(one_arm), 4.0),
    }


LEXICON = Lexicon(
    triggers={"stop": "halt", "no": "shake", "huge": "expand", "below": "press", "hello": "wave"},
    words={
        "subject": ("she", "he", "everyone", "anna", "tom", "they"),
        "past": ("cooked", "painted", "drove", "called", "opened", "visited", "carried", "cleaned", "sold",
                 "fixed", "borrowed"),
        "noun": ("kitchen", "garden", "window", "car", "letter", "song", "door", "bridge", "train", "river",
                 "table", "shop", "bike", "coffee", "neighbour", "dog"),
        "adjective": ("red", "quiet", "tiny", "heavy", "bright", "warm", "early", "empty", "green"),
        "place": ("near", "behind", "across", "inside", "outside"),
        "adverb": ("yesterday", "later", "often", "carefully", "soon", "twice"),
        "object": ("her", "him", "us"),
    },
    plain=("<subject> <past> the <adjective> <noun>", "we walked <place> the <noun> <adverb>",
           "<subject> <past> it <adverb>", "the <noun> was <adjective>", "i think the <noun> is <place> the <noun>",
           "then <subject> <past> the <noun>", "they told <object> about the <noun>"),
    trigger_clauses={
        "stop": ("_", "please _", "_ it", "<subject> said _"),
        "no": ("_", "oh _", "_ <subject> <past> it", "_ not the <noun>"),
        "huge": ("a _ <noun>", "it was _", "the <noun> was _"),
        "below": ("_ the <noun>", "right _", "it fell _"),
        "hello": ("_", "_ <object>", "<subject> said _"),
    },
    asr_style=False,
)

BASE = BaseMotion(
    sway={"b_spine0": (0.6, 0.5, 0.6), "b_spine1": (0.5, 0.4, 0.5), "b_spine2": (0.4, 0.3, 0.4),
          "b_spine3": (0.3, 0.3, 0.3), "b_neck0": (0.8, 0.8, 0.5), "b_head": (1.0, 1.4, 0.6),
          "b_r_arm": (0.5, 0.4, 0.5), "b_r_forearm": (0.8, 0.0, 0.0)},
    beat_shape={"b_r_forearm": (-1.0, 0.0, 0.0), "b_r_wrist": (-0.6, 0.0, 0.4)},  # elbow flexes, wrist flicks
    posture=_posture(),
    speaker_jitter=0.8,
    drift_scale=0.6,
    spontaneous=_spontaneous(),
    spontaneous_per_minute=3.0,
    beat_share=(0.25, 0.75),
    beat_scale=(0.6, 1.5),
    sway_scale=(0.5, 1.6),
)

SPEC = CorpusSpec(
    name="studio",
    description="62-joint TWH-style rig, XYZ order, 30 fps, GENEA 2022 layout; five triggers, 1.1-1.6-s gestures",
    rig=RIG, gestures=GESTURES, lexicon=LEXICON, speech=Speech(trigger_clause_share=0.75), base=BASE, fps=30.0,
    layout="genea2022", n_test=3,
)
