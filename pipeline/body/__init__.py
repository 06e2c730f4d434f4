"""The body: the data model (skeletons and motions as arrays), kinematics, which joints are what, leg IK, units.

Below every stage: it imports nothing else of the package.

- :mod:`~pipeline.body.motion`: :class:`~pipeline.body.motion.Motion`, the clip's channels exactly as a BVH lists them;
- :mod:`~pipeline.body.kinematics`: Euler channels <-> rotations and quaternions, forward kinematics;
- :mod:`~pipeline.body.semantics`: knees, hips, feet, legs, floor, leg length, facing and travel directions;
- :mod:`~pipeline.body.rig_landmarks`: the joints every rig has, and the skeleton-independent curve they trace;
- :mod:`~pipeline.body.leg_ik`: analytic two-bone leg IK;
- :mod:`~pipeline.body.units`: the clip's length unit, guessed from its height.
"""
