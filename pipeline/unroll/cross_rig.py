"""A retime across skeletons (issue #28): B keeps its rig, only the timing comes from A.

Joint angles of two rigs are not comparable, so the matched curves are the body landmarks both rigs have
(:mod:`pipeline.body.rig_landmarks`: hips, knees, ankles, toes, wrists, head, in the walker's own frame, in leg
lengths); the landmarks of the energy are the events, which are found on any rig. Each clip is unrolled alone
(:func:`pipeline.unroll.pair_lift.unroll_clip`): its own channels are what the retime samples.
"""

from __future__ import annotations

from dataclasses import replace

from pipeline.body.kinematics import ClipKinematics
from pipeline.body.motion import Motion
from pipeline.body.rig_landmarks import LandmarkJointsError, common_landmarks, find_body_landmarks, landmark_curve
from pipeline.unroll.curve import JointCurve, UnrollOptions
from pipeline.unroll.pair_lift import unroll_clip

#: Fewer common landmarks than this cannot describe a walk (both legs' hip, knee and foot).
MIN_LANDMARKS = 6


def landmark_pair(a: Motion, b: Motion, options: UnrollOptions, kinematics: tuple[ClipKinematics, ClipKinematics],
                  up_axis: str = "Y") -> tuple[JointCurve, JointCurve, dict]:
    """Each clip's own curve, with the common body landmarks' curve as its matching values, and a record of the
    landmarks used (``landmarks_used``) and each clip's joint for them.

    Raises
    ------
    pipeline.body.rig_landmarks.LandmarkJointsError
        A clip whose legs cannot be identified (naming what is missing), or too few landmarks in common.
    """
    bodies = [find_body_landmarks(m, up_axis, k) for m, k in zip((a, b), kinematics, strict=True)]
    names = common_landmarks(*bodies)
    if len(names) < MIN_LANDMARKS:
        raise LandmarkJointsError(f"cannot retime across skeletons: {a.source or 'A'} and {b.source or 'B'} "
                                  f"share only {names} of the body landmarks")
    curves = []
    for motion, body, kin in zip((a, b), bodies, kinematics, strict=True):
        c = unroll_clip(motion, options, kin)
        curves.append(replace(c, matching_values=landmark_curve(motion, body, names, c.first_frame, c.n_frames,
                                                                up_axis, kin)))
    record = {"landmarks_used": names,
              "joints": [{n: m.skeleton.joints[body.joints[n]].name for n in names}
                         for m, body in zip((a, b), bodies, strict=True)]}
    return curves[0], curves[1], record
