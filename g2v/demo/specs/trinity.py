"""The default demo: a Trinity-like speaker at 59.94 fps, six trigger words, six 1.2-s planted gestures.

Rig. Trinity's joint names (the built-in ``trinity`` joint map picks the 15 canonical joints), 35 joints;
``Hips`` has ``Xposition Yposition Zposition Zrotation Xrotation Yrotation``, every other joint
``Zrotation Xrotation Yrotation`` (R = Rz @ Rx @ Ry), so poses are (z, x, y) in degrees. Under the
x-reflection a left joint's angles are its right twin's with z and y negated. The rest pose lets the
arms hang by the sides with the elbows slightly bent and the fingers slightly curled.

Planted gestures (1.2 s each, longer than one 20-frame chunk at 20 fps), told apart by which canonical
joints they move and where: point (right arm forward), raise (right arm overhead), sweep (both arms
forward then wide open), nod (neck and head pitch twice), shrug (shoulders up, forearms out, palms up),
chest (both hands to the chest). Every key pose keeps the middle (X) angle within +-70 degrees.

Spontaneous movements of the base motion: adjust (straighten up, shoulders back), face (the left hand
to the chin), hands (hands together low in front). `g2v.demo.relation`'s docstring gives how far they
stay from every planted gesture's acceptance region.

Layout: Trinity / GENEA 2020 (Motion/*.bvh, Transcripts/*.json in Google Speech-to-Text JSON).
"""
from __future__ import annotations

from g2v.demo.animate import BaseMotion
from g2v.demo.gestures import Gesture, Pose
from g2v.demo.grammar import Lexicon
from g2v.demo.rig import Rig, RigJoint, mirrored
from g2v.demo.spec import CorpusSpec
from g2v.demo.timeline import Speech
from g2v.motion.skeleton import CANONICAL_JOINTS

ROOT = "Hips"


def _joints() -> tuple[RigJoint, ...]:
    """All joints in BVH hierarchy order (depth first: spine and head, right arm, left arm, legs)."""
    spine = [
        RigJoint(ROOT, None, (0.0, 0.0, 0.0)),
        RigJoint("Spine", ROOT, (0.0, 7.0, 0.0)),
        RigJoint("Spine1", "Spine", (0.0, 10.0, 0.0)),
        RigJoint("Spine2", "Spine1", (0.0, 10.0, 0.0)),
        RigJoint("Spine3", "Spine2", (0.0, 10.0, 0.0)),
        RigJoint("Neck", "Spine3", (0.0, 12.0, 0.0)),
        RigJoint("Neck1", "Neck", (0.0, 5.0, 0.0)),
        RigJoint("Head", "Neck1", (0.0, 6.0, 0.0), end_site=(0.0, 15.0, 0.0)),
    ]
    right_arm = [
        RigJoint("RightShoulder", "Spine3", (-3.5, 8.0, 0.0)),
        RigJoint("RightArm", "RightShoulder", (-14.0, 0.0, 0.0)),
        RigJoint("RightForeArm", "RightArm", (-28.0, 0.0, 0.0)),
        RigJoint("RightHand", "RightForeArm", (-25.0, 0.0, 0.0)),
        RigJoint("RightHandThumb1", "RightHand", (-3.0, -1.0, 3.0), end_site=(-4.0, 0.0, 2.5)),
        RigJoint("RightHandIndex1", "RightHand", (-9.0, 0.0, 2.0)),
        RigJoint("RightHandIndex2", "RightHandIndex1", (-4.0, 0.0, 0.0), end_site=(-3.0, 0.0, 0.0)),
    ]
    right_leg = [
        RigJoint("RightUpLeg", ROOT, (-9.0, 0.0, 0.0)),
        RigJoint("RightLeg", "RightUpLeg", (0.0, -43.0, 0.0)),
        RigJoint("RightFoot", "RightLeg", (0.0, -42.0, 0.0), end_site=(0.0, -7.0, 14.0)),
    ]
    return tuple(spine + right_arm + mirrored(right_arm, "Right", "Left")
                 + right_leg + mirrored(right_leg, "Right", "Left"))


RIG = Rig(
    "trinity", _joints(), "ZXY",
    rest={
        # Upper arm hangs down and a little out; elbow bent forward; fingers curled.
        "RightArm": (78.0, 0.0, 4.0),
        "RightForeArm": (0.0, 0.0, 18.0),
        "RightHand": (0.0, -10.0, 4.0),
        "RightHandIndex1": (0.0, 0.0, 12.0),
        "RightHandIndex2": (0.0, 0.0, 15.0),
        "RightHandThumb1": (0.0, 0.0, 10.0),
        "Neck": (0.0, 3.0, 0.0),
        "Head": (0.0, -3.0, 0.0),
    },
    canonical={c: c for c in CANONICAL_JOINTS}, joint_map="trinity", right="Right", left="Left",
    hips_height=92.0)
SECONDS = 1.2


def _point() -> Gesture:
    pose: Pose = {"RightArm": (0.0, -10.0, 80.0), "RightForeArm": (0.0, 0.0, 5.0),
                  "RightHand": (0.0, 0.0, 0.0), "RightHandIndex1": (0.0, 0.0, 0.0),
                  "RightHandIndex2": (0.0, 0.0, 0.0), "Spine2": (0.0, 0.0, -4.0),
                  "Spine3": (0.0, 0.0, -4.0)}
    return Gesture("point", "right arm raised forward to shoulder height, index finger extended, "
                            "upper body turned slightly right", SECONDS, ((0.3, pose), (0.75, pose)))


def _raise() -> Gesture:
    pose: Pose = {"RightArm": (-70.0, 0.0, 10.0), "RightForeArm": (0.0, 0.0, 10.0),
                  "RightHand": (0.0, 0.0, 0.0), "Head": (0.0, -8.0, 0.0)}
    return Gesture("raise", "right hand raised high above the head, arm out to the side, head tilted back",
                   SECONDS, ((0.35, pose), (0.7, pose)))


def _sweep() -> Gesture:
    together: Pose = {"RightArm": (30.0, 0.0, 70.0), "RightForeArm": (0.0, -20.0, 30.0)}
    wide: Pose = {"RightArm": (10.0, 0.0, 20.0), "RightForeArm": (0.0, -40.0, 15.0),
                  "RightHand": (0.0, -60.0, 0.0), "Spine3": (0.0, -4.0, 0.0)}
    return Gesture("sweep", "both arms brought forward together, then swept wide open to the sides, "
                            "palms turning up", SECONDS, ((0.3, together), (0.68, wide)), two_handed=True)


def _nod() -> Gesture:
    down: Pose = {"Spine2": (0.0, 3.0, 0.0), "Spine3": (0.0, 4.0, 0.0), "Neck": (0.0, 18.0, 0.0),
                  "Neck1": (0.0, 14.0, 0.0), "Head": (0.0, 20.0, 0.0)}
    back: Pose = {"Spine3": (0.0, 0.5, 0.0), "Neck": (0.0, -3.0, 0.0), "Neck1": (0.0, -4.0, 0.0),
                  "Head": (0.0, -10.0, 0.0)}
    return Gesture("nod", "two nods of the head and neck", SECONDS,
                   ((0.22, down), (0.42, back), (0.62, down), (0.8, back)))


def _shrug() -> Gesture:
    pose: Pose = {"RightShoulder": (-20.0, 0.0, 0.0), "RightArm": (70.0, -30.0, 10.0),
                  "RightForeArm": (0.0, -40.0, 85.0), "RightHand": (0.0, -55.0, 0.0),
                  "Head": (8.0, 0.0, 0.0), "Neck": (0.0, -3.0, 0.0)}
    return Gesture("shrug", "shoulders raised, elbows bent with the forearms out to the sides and palms "
                            "up, head tilted", SECONDS, ((0.35, pose), (0.68, pose)), two_handed=True)


def _chest() -> Gesture:
    pose: Pose = {"RightArm": (75.0, 40.0, 15.0), "RightForeArm": (0.0, 0.0, 130.0),
                  "RightHand": (0.0, -30.0, 0.0), "Spine3": (0.0, 4.0, 0.0), "Head": (0.0, 8.0, 0.0)}
    return Gesture("chest", "both hands brought to the chest, head lowered", SECONDS,
                   ((0.35, pose), (0.7, pose)), two_handed=True)


GESTURES = {g.name: g for g in (_point(), _raise(), _sweep(), _nod(), _shrug(), _chest())}


def _left(pose: Pose) -> Pose:
    """A pose written for the right arm, performed by the left one."""
    return {RIG.twin(n): tuple(RIG.mirror_angles(a)) for n, a in pose.items()}


def _spontaneous() -> tuple[Gesture, ...]:
    straight: Pose = {"Spine1": (0.0, -3.0, 0.0), "Spine2": (0.0, -3.0, 0.0), "Spine3": (0.0, -2.0, 0.0),
                      "RightShoulder": (-6.0, 0.0, -5.0), "Head": (0.0, -6.0, 0.0)}
    chin: Pose = {"RightArm": (55.0, 35.0, 45.0), "RightForeArm": (0.0, 0.0, 145.0),
                  "RightHand": (0.0, -20.0, 0.0), "Head": (0.0, 6.0, 0.0)}
    low: Pose = {"RightArm": (80.0, 30.0, 25.0), "RightForeArm": (0.0, 0.0, 35.0), "RightHand": (0.0, -15.0, 0.0)}
    return (
        Gesture("adjust", "straightens up, shoulders drawn back, head up", 1.4,
                ((0.4, straight), (0.7, straight)), two_handed=True),
        Gesture("face", "left hand brought to the chin", 1.6, ((0.35, _left(chin)), (0.7, _left(chin)))),
        Gesture("hands", "hands brought together low in front", 1.3, ((0.35, low), (0.72, low)), two_handed=True),
    )


def _posture() -> dict:
    """Postural synergies (pattern per degree, size in degrees): what speakers differ in and drift along."""
    one_arm: Pose = {"RightArm": (-0.6, 0.0, 0.6), "RightForeArm": (0.0, 0.0, 1.0)}
    return {
        "slouch": ({"Spine1": (0.0, 1.0, 0.0), "Spine2": (0.0, 1.0, 0.0), "Spine3": (0.0, 1.0, 0.0),
                    "Neck": (0.0, -1.0, 0.0), "Head": (0.0, -1.0, 0.0)}, 2.0),
        "lean": ({"Spine": (1.0, 0.0, 0.0), "Spine1": (0.5, 0.0, 0.0), "Neck": (-0.8, 0.0, 0.0),
                  "Head": (-0.5, 0.0, 0.0)}, 1.5),
        "turn": ({"Spine2": (0.0, 0.0, 0.7), "Spine3": (0.0, 0.0, 0.7), "Neck": (0.0, 0.0, -0.5),
                  "Head": (0.0, 0.0, -0.8)}, 1.5),
        "head_pitch": ({"Neck": (0.0, 0.5, 0.0), "Head": (0.0, 1.0, 0.0)}, 2.5),
        "head_yaw": ({"Neck": (0.0, 0.0, 0.5), "Head": (0.0, 0.0, 1.0)}, 3.0),
        "head_roll": ({"Head": (1.0, 0.0, 0.0)}, 2.0),
        "shoulders": (RIG.with_left_side({"RightShoulder": (-1.0, 0.0, 0.0)}), 2.0),   # both up or down
        "arms_out": (RIG.with_left_side({"RightArm": (-1.0, 0.0, 0.0)}), 3.0),
        "arms_forward": (RIG.with_left_side({"RightArm": (0.0, 0.0, 1.0)}), 3.0),
        "elbows": (RIG.with_left_side({"RightForeArm": (0.0, 0.0, 1.0), "RightHand": (0.0, -0.3, 0.0)}), 4.0),
        "right_arm": (one_arm, 3.0),
        "left_arm": (_left(one_arm), 3.0),
    }


LEXICON = Lexicon(
    triggers={"there": "point", "everything": "sweep", "yes": "nod", "maybe": "shrug", "myself": "chest",
              "up": "raise"},
    words={
        "subject": ("I", "we", "you", "they", "people"),
        "verb": ("build", "see", "take", "make", "find", "show", "try", "learn", "use", "need", "want",
                 "like", "give", "keep"),
        "verb3": ("works", "grows", "moves", "changes", "helps", "looks", "starts", "runs"),
        "past": ("made", "built", "found", "fixed", "tried", "learned", "wrote"),
        "adjective": ("small", "big", "new", "old", "simple", "strange", "good", "real", "different", "whole"),
        "noun": ("model", "data", "idea", "picture", "problem", "result", "system", "computer", "network",
                 "story", "world", "question", "answer", "brain", "machine", "book"),
        "adverb": ("quickly", "today", "again", "slowly", "together", "now", "really", "well"),
        "modal": ("can", "will", "should", "might", "could"),
        "pronoun": ("it", "them", "this", "that"),
    },
    plain=("<subject> <verb> the <adjective> <noun>", "<subject> <modal> <verb> a <noun> <adverb>",
           "the <noun> <verb3> <adverb>", "<subject> <verb> <pronoun> <adverb>", "it's a <adjective> <noun>",
           "I'm going to <verb> the <noun>", "so <subject> <past> the <noun>"),
    # Short clauses (1-4 words) around the trigger keep the planted events dense.
    trigger_clauses={
        "there": ("over _", "look _", "put <pronoun> _", "<subject> <verb> it _"),
        "everything": ("_", "<subject> <verb> _", "_ <verb3>", "_ is <adjective>"),
        "yes": ("_", "_ <subject> <verb> <pronoun>"),
        "maybe": ("_", "_ <subject> <modal>", "_ <subject> <verb> <pronoun>"),
        "myself": ("I <past> it _", "I did it _"),
        "up": ("pick it _", "<pronoun> goes _", "look _"),
    },
    comma_after=frozenset({"yes"}),
)

BASE = BaseMotion(
    sway={"Spine": (0.6, 0.5, 0.4), "Spine1": (0.5, 0.4, 0.3), "Spine2": (0.4, 0.3, 0.3),
          "Spine3": (0.3, 0.3, 0.3), "Neck": (0.4, 0.6, 0.8), "Neck1": (0.3, 0.5, 0.6),
          "Head": (0.5, 0.8, 1.2), "RightArm": (0.5, 0.3, 0.5), "RightForeArm": (0.0, 0.0, 0.6)},
    beat_shape={"RightForeArm": (0.0, 0.0, 1.0), "RightHand": (0.0, -0.8, 0.0)},  # elbow flexes, wrist flicks
    posture=_posture(),
    spontaneous=_spontaneous(),
    spontaneous_per_minute=2.0,
)

SPEC = CorpusSpec(
    name="trinity",
    description="Trinity-like speaker, 59.94 fps, Trinity layout; six triggers, six 1.2-s planted gestures",
    rig=RIG, gestures=GESTURES, lexicon=LEXICON, speech=Speech(), base=BASE, fps=59.94, layout="trinity",
)
