"""The generator's closed-form gait model (:mod:`pipeline.synth.gait`, whose module docstring describes it): phase and
time, the root path, the foot schedule with its pauses (a two-footed jump, a turn on the spot), the hips' height and
the legs' inverse kinematics, all as functions of animation time.

Units: centimetres (times ``scale``) and radians inside; ``prm`` is a :class:`pipeline.synth.gait.GaitParams`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from pipeline.body.kinematics import axis_rotation

#: Fraction of a step with both feet on the ground.
DS = 0.2
#: Heel rise begins at this fraction of a stance.
HEEL_RISE_FROM = 0.7
#: Pitch of the foot (heel up, about the toe joint) at toe-off, degrees: the ankle then stands
#: ``ANKLE_H cos b + TOE_FWD sin b - ANKLE_H`` ~ 6.7 cm higher and ``TOE_FWD (1 - cos b) + ANKLE_H sin b`` ~ 7.5 cm
#: further forward than on the flat foot (at scale 1).
HEEL_PITCH_DEG = 40.0
#: Fraction of a swing over which the foot's pitch eases from the heel rise's back to level.
SWING_BLEND = 0.5
#: Duration of a jump's pause (crouch, flight, landing), seconds; the flight is ``JUMP_FLIGHT`` of it.
JUMP_S = 1.2
JUMP_FLIGHT = (0.35, 0.65)
#: Crouch before take-off and after landing (hip drop), cm at scale 1.
_JUMP_CROUCH_CM = 12.0
#: Duration of a turn on the spot, seconds; peak lift of its shuffles, cm at scale 1.
SPOT_TURN_S = 1.6
_SHUFFLE_LIFT_CM = 3.0

# Skeleton geometry at scale 1, centimetres.
_HIP_HALF_WIDTH = 9.0
_HIP_DROP = 3.0
_THIGH = 44.0
_SHANK = 42.0
_ANKLE_H = 7.0
_TOE_FWD = 13.0
_TOE_TIP = 5.0


def _smoothstep(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk 0 -> 1 on [0, 1] (clamped outside): 10u^3 - 15u^4 + 6u^5."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def _ramp_integral(p: np.ndarray, n: float) -> np.ndarray:
    """Integral over [0, p] of the speed profile: smoothstep up over [0, 1], 1, smoothstep down over [n-1, n]."""

    def S(u):  # integral of the smoothstep from 0 to min(u, 1)
        uc = np.clip(u, 0.0, 1.0)
        return uc ** 4 * (2.5 + uc * (-3.0 + uc))

    p = np.clip(p, 0.0, n)
    # full speed after the up-ramp, minus what the down-ramp over [n-1, n] falls short of full speed
    up = S(p) + np.maximum(p - 1.0, 0.0)
    down_deficit = np.maximum(p - (n - 1.0), 0.0) - (S(1.0) - S(np.minimum(n - p, 1.0)))
    return up - down_deficit


class _Model:
    """The generator's closed-form gait as functions of animation time ``tau`` (s)."""

    def __init__(self, prm) -> None:
        self.prm = prm
        s = prm.scale
        self.n = int(prm.n_steps)
        self.T = 60.0 / prm.cadence
        sign = 1.0 if prm.limp_side == "left" else -1.0
        # alpha > 0 lengthens even steps (left swings), i.e. shortens the left leg's single stance.
        self.alpha = 0.3 * prm.limp * sign
        self.step = prm.stride_length / 2.0 * s
        self.L1, self.L2 = _THIGH * s, _SHANK * s
        self.w, self.drop, self.ankle_h = _HIP_HALF_WIDTH * s, _HIP_DROP * s, _ANKLE_H * s
        self.stagger = 0.15 * self.step  # standing feet staggered: the first swing foot starts behind
        self.h0 = math.radians(prm.heading_deg)
        self.c = math.radians(prm.turn_rate_deg_per_step) / self.step  # heading change per unit of travel
        self.t_start = prm.start_frames / prm.fps
        # Pauses (a jump, a turn on the spot) between steps: (step k, kind, duration s, walk-time start s_j,
        # extended-phase start qs_j). The extended phase ``q`` counts steps and, during pause j, runs from qs_j
        # to qs_j + 1 while the walk phase ``p`` is held at k; swings and contacts are scheduled in ``q``.
        self.pauses: list[tuple[int, str, float, float, float]] = []
        todo = sorted([(k, "jump", JUMP_S) for k in prm.all_jump_steps()]
                      + [(prm.spot_turn_step, "turn", SPOT_TURN_S)] * (prm.spot_turn_step is not None))
        acc = 0.0
        for i, (k, kind, dur) in enumerate(todo):
            self.pauses.append((int(k), kind, dur, float(self._t_of_p(float(k))) + acc, float(k + i)))
            acc += dur
        self.t_walk = self._t_of_p(float(self.n))
        if self.pauses:
            self.t_walk = self.t_walk + acc
        self.q_end = float(self.n + len(self.pauses))
        self.X_end = float(self.travel(np.array(float(self.n))))
        self._spot = [(float(self.travel(np.array(float(k)))), math.radians(prm.spot_turn_deg))
                      for k, kind, *_ in self.pauses if kind == "turn"]
        self._turn = None
        if prm.turn_step is not None:
            # The turn runs over the travel of step ``turn_step`` (phase k to k + 1); the path is integrated.
            x0 = float(self.travel(np.array(float(prm.turn_step))))
            x1 = float(self.travel(np.array(float(prm.turn_step + 1))))
            grid = np.linspace(-2.0 * self.step, self.X_end + 2.0 * self.step, 20001)
            self._turn = (x0, max(x1 - x0, 1e-9), math.radians(prm.turn_deg))
            h = self.heading(grid)
            dx = np.diff(grid)
            xs = np.concatenate([[0.0], np.cumsum(0.5 * (np.sin(h[1:]) + np.sin(h[:-1])) * dx)])
            zs = np.concatenate([[0.0], np.cumsum(0.5 * (np.cos(h[1:]) + np.cos(h[:-1])) * dx)])
            self._path_table = (grid, xs - np.interp(0.0, grid, xs), zs - np.interp(0.0, grid, zs))
        if self._spot:
            self._path_table = self._spot_path_table()
        self._plan_feet()

    # phase <-> time -----------------------------------------------------------------------------------------
    def _t_of_p(self, p):
        return self.T * (p + (self.alpha / math.pi) * (1.0 - np.cos(math.pi * p)))

    def phase(self, tau: np.ndarray) -> np.ndarray:
        """Gait phase at animation time ``tau`` (Newton on the monotone ``t(p)``, exact to 1e-13)."""
        tw = np.clip(np.asarray(tau, dtype=np.float64) - self.t_start, 0.0, self.t_walk)
        if self.pauses:
            tw0 = tw
            tw = tw0.copy()
            for _, _, dur, s0, _ in self.pauses:
                tw = tw - np.clip(tw0 - s0, 0.0, dur)
        p = tw / self.T
        for _ in range(60):
            g = self._t_of_p(p) - tw
            p = p - g / (self.T * (1.0 + self.alpha * np.sin(math.pi * p)))
            if np.max(np.abs(g)) < 1e-14:
                break
        return np.clip(p, 0.0, float(self.n))

    def tau_of_phase(self, p: float) -> float:
        """Animation time of extended phase ``p`` (the walk phase when there are no pauses)."""
        q, extra = p, 0.0
        for _, _, dur, s0, qs in self.pauses:
            if q >= qs + 1.0:
                p, extra = p - 1.0, extra + dur
            elif q > qs:
                return float(self.t_start + s0 + (q - qs) * dur)
        if not self.pauses:
            return float(self.t_start + self._t_of_p(p))
        return float(self.t_start + self._t_of_p(p) + extra)

    def progress(self, tau: np.ndarray) -> list[np.ndarray]:
        """Per pause, its progress 0 -> 1 (linear in time) at animation times ``tau``."""
        tw = np.clip(np.asarray(tau, dtype=np.float64) - self.t_start, 0.0, self.t_walk)
        return [np.clip((tw - s0) / dur, 0.0, 1.0) for _, _, dur, s0, _ in self.pauses]

    # root path -----------------------------------------------------------------------------------------------
    def travel(self, p):
        """Travel of the hips at walk phase ``p``: one speed ramp (0 -> 1 -> 0) per stretch between pauses."""
        if not self.pauses:
            return self.step * _ramp_integral(p, self.n)
        edges = [0] + [k for k, *_ in self.pauses] + [self.n]
        p = np.asarray(p, dtype=np.float64)
        return self.step * sum(_ramp_integral(p - a, float(b - a)) for a, b in zip(edges[:-1], edges[1:], strict=True))

    def path_heading(self, X):
        """Heading of the path at travel ``X``: :meth:`heading` plus every turn on the spot passed (X beyond it)."""
        h = self.heading(X)
        for xk, amount in self._spot:
            h = h + amount * (np.asarray(X, dtype=np.float64) > xk)
        return h

    def _spot_path_table(self):
        """The path integrated piecewise between turns on the spot (the heading steps there, at zero speed)."""
        lo, hi = -2.0 * self.step, self.X_end + 2.0 * self.step
        edges = [lo] + [xk for xk, _ in self._spot] + [hi]
        grids, xs, zs, x0, z0 = [], [], [], 0.0, 0.0
        for i, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
            g = np.linspace(a, b, max(int(20000 * (b - a) / (hi - lo)), 2) + 1)
            h = self.heading(g) + sum(amount for _, amount in self._spot[:i])
            dx = np.diff(g)
            gx = x0 + np.concatenate([[0.0], np.cumsum(0.5 * (np.sin(h[1:]) + np.sin(h[:-1])) * dx)])
            gz = z0 + np.concatenate([[0.0], np.cumsum(0.5 * (np.cos(h[1:]) + np.cos(h[:-1])) * dx)])
            grids.append(g)
            xs.append(gx)
            zs.append(gz)
            x0, z0 = float(gx[-1]), float(gz[-1])
        grid, x, z = np.concatenate(grids), np.concatenate(xs), np.concatenate(zs)
        return grid, x - np.interp(0.0, grid, x), z - np.interp(0.0, grid, z)

    def heading(self, X):
        h = self.h0 + self.c * X
        if self._turn is not None:
            x0, length, amount = self._turn
            h = h + amount * _smoothstep((np.asarray(X, dtype=np.float64) - x0) / length)
        return h

    def path(self, X):
        """World (x, z) of the path point at travel ``X`` (closed-form arc of constant curvature ``c``; integrated
        numerically with a ``turn_step``)."""
        X = np.asarray(X, dtype=np.float64)
        if self._turn is not None or self._spot:
            grid, xs, zs = self._path_table
            return np.interp(X, grid, xs), np.interp(X, grid, zs)
        if abs(self.c) < 1e-15:
            return X * math.sin(self.h0), X * math.cos(self.h0)
        h = self.h0 + self.c * X
        return (math.cos(self.h0) - np.cos(h)) / self.c, (np.sin(h) - math.sin(self.h0)) / self.c

    # feet ----------------------------------------------------------------------------------------------------
    def _plan_feet(self) -> None:
        """Plants (world ankle (x, z), foot heading) per foot and the swing schedule in extended phase.

        ``swings[foot]`` lists ``(step k or -1 in a pause, q_lift, q_land, peak lift cm, heel-rise pitch rad)``, in
        order; ``plants[foot][i]`` is where the foot stands (its flat-foot ankle) before swing ``i``.
        """
        n = self.n
        heel = math.radians(HEEL_PITCH_DEG)
        sides = (1.0, -1.0)
        plants = {f: [self._foot_world(f, (-1.0 if f == 0 else 1.0) * self.stagger / 2, sides[f])] for f in (0, 1)}
        items: dict[int, list[tuple[Any, ...]]] = {0: [], 1: []}  # (q_lift, q_land, target plant, lift, heel, k)
        ends = [k for k, *_ in self.pauses] + [n]
        for k in range(n):
            foot = k % 2
            seg_end = min(e for e in ends if e > k)
            q_off = float(sum(1 for kj, *_ in self.pauses if kj <= k))
            if k >= seg_end - 2:  # last two landings before a stop: side by side, the last swing foot ahead
                fwd = self.stagger / 2 if k == seg_end - 1 else -self.stagger / 2
                if seg_end == n:
                    target = self._foot_world(foot, self.X_end + fwd, sides[foot])
                else:
                    target = self._stop_point(seg_end, sides[foot] * self.w, fwd, 0.0)
            else:
                target = self._foot_world(foot, float(self.travel(np.array(k + 1.5 - DS / 2))), sides[foot])
            lift = self.step_lift(k)
            if not self.pauses:
                items[foot].append((float(k), float(k + 1 - DS), target, lift, heel, k))
            else:
                # The first step after a pause starts like the clip's first step: no heel rise before it (one
                # would bend that knee past the other while both feet are still down).
                hr = 0.0 if any(kj == k for kj, *_ in self.pauses) else heel
                items[foot].append((k + q_off, k + 1 - DS + q_off, target, lift, hr, k))
        for k, kind, _, _, qs in self.pauses:
            # Where each foot stands during the pause: after step k - 1 (its foot ahead) and k - 2 (behind).
            fwd = {(k - 1) % 2: self.stagger / 2, k % 2: -self.stagger / 2}
            if kind == "jump":
                for f in (0, 1):
                    here = self._stop_point(k, sides[f] * self.w, fwd[f], 0.0)
                    items[f].append((qs + JUMP_FLIGHT[0], qs + JUMP_FLIGHT[1], here, self.prm.jump_height, 0.0, -1))
            else:
                # Four shuffles, the foot of step k first (so that its last shuffle is well before step k):
                # first foot to 1/3 of the turn, second to 2/3, first to all of it, second to all of it.
                amount = math.radians(self.prm.spot_turn_deg)
                order = (k % 2, (k + 1) % 2, k % 2, (k + 1) % 2)
                frac = (1.0 / 3.0, 2.0 / 3.0, 1.0, 1.0)
                for i, (f, a) in enumerate(zip(order, frac, strict=True)):
                    target = self._stop_point(k, sides[f] * self.w, fwd[f], a * amount)
                    items[f].append((qs + (i + 0.1) / 4.0, qs + (i + 0.9) / 4.0, target, _SHUFFLE_LIFT_CM, 0.0, -1))
        swings: dict[int, list[Any]] = {0: [], 1: []}
        for f in (0, 1):
            for q0, q1, target, lift, hr, k in sorted(items[f], key=lambda it: it[0]):
                plants[f].append(target)
                swings[f].append((k, q0, q1, lift, hr))
        self.plants = plants
        self.swings = swings

    def step_lift(self, k: int) -> float:
        """Peak lift of step ``k``'s foot, cm at scale 1: an obstacle's, a stylised high knee's or a normal swing's."""
        if k in self.prm.all_obstacle_steps():
            return self.prm.obstacle_lift
        if k in self.prm.high_knee_steps:
            return self.prm.high_knee_lift
        return self.prm.swing_lift

    def _stop_point(self, k: int, left: float, fwd: float, turned: float):
        """World (x, z) and heading of a point ``left``, ``fwd`` of the hips where they stop before step ``k``,
        in the body frame turned by ``turned`` radians about the hips (a foot during a turn on the spot)."""
        X = float(self.travel(np.array(float(k))))
        x, z = self.path(np.array(X))
        h = float(self.heading(X)) + sum(a for xk, a in self._spot if X > xk) + turned
        return np.array([float(x) + left * math.cos(h) + fwd * math.sin(h),
                         float(z) - left * math.sin(h) + fwd * math.cos(h)]), h

    def _foot_world(self, foot: int, X_plant: float, side: float):
        x, z = self.path(np.array(X_plant))
        h = float(self.path_heading(X_plant)) if self._spot else float(self.heading(X_plant))
        return np.array([float(x) + side * self.w * math.cos(h), float(z) - side * self.w * math.sin(h)]), h

    def foot(self, foot: int, p: np.ndarray):
        """World ankle (x, y, z), foot heading and foot pitch (rad, heel up) of one foot at phases ``p``.

        The foot is a rigid body with its toe joint ``t = (0, -ankle_h, toe_fwd)`` from the ankle in the foot's
        frame ``R_y(heading) R_x(pitch)``. A *base* path is planned as for a level foot: the flat-foot ankle,
        fixed at the plant through a stance and moving on a minimum-jerk path with a ``sin^2`` lift in a swing.
        The toe joint is where the base path puts a level foot's toe, ``base + R_y(h) t``, always; the ankle is
        ``toe - R_y(h) R_x(pitch) t``. So through a stance the toe stays exactly where it was planted (with
        ``pitch = 0`` the ankle too); over the heel rise the foot pitches about the toe, the ankle on an arc
        around it; the swing lifts off from the toe and brings the foot level again.
        """
        pl = self.plants[foot]
        xz = np.broadcast_to(pl[0][0], p.shape + (2,)).copy()
        hf = np.full(p.shape, pl[0][1])
        y = np.full(p.shape, self.ankle_h)
        pitch = np.zeros(p.shape)
        prev_land = None
        for i, (_, p0, p1, lift, heel) in enumerate(self.swings[foot]):
            u = (p - p0) / (p1 - p0)
            a = _smoothstep(u)[..., None]
            (xa, ha), (xb, hb) = pl[i], pl[i + 1]
            moving = p > p0
            xz = np.where(moving[..., None], xa + a * (xb - xa), xz)
            hf = np.where(moving, ha + a[..., 0] * (hb - ha), hf)
            in_swing = (u > 0) & (u < 1)
            y = np.where(in_swing, self.ankle_h + lift * self.prm.scale * np.sin(math.pi * u) ** 2, y)
            if prev_land is not None:
                # Heel rise over the end of the stance that precedes this swing: pitch = B S(v), v: 0 -> 1 at
                # toe-off (S the minimum-jerk smoothstep); over the first SWING_BLEND of the swing the foot comes
                # level again, pitch = B (1 - S(u / SWING_BLEND)). The pitch is C2 (zero rate at toe-off), so the
                # ankle and every leg angle are smooth there; a level foot's toe-off (the old model) was at rest
                # too. Easing the pitch out over half the swing keeps the ankle moving forward through it (the
                # toe's minimum-jerk path starts slowly, and bringing the foot level moves the ankle back
                # relative to the toe).
                st0 = prev_land
                v = (p - (st0 + HEEL_RISE_FROM * (p0 - st0))) / ((1.0 - HEEL_RISE_FROM) * (p0 - st0))
                pitch = np.where((p > st0) & (p <= p0), heel * _smoothstep(v), pitch)
                pitch = np.where(in_swing, heel * (1.0 - _smoothstep(u / SWING_BLEND)), pitch)
            prev_land = p1
        # Ankle = base + R_y(h) (t - R_x(pitch) t): zero for a level foot.
        a_h, t_f = self.ankle_h, _TOE_FWD * self.prm.scale
        up = a_h * np.cos(pitch) + t_f * np.sin(pitch) - a_h
        fwd = t_f * (1.0 - np.cos(pitch)) + a_h * np.sin(pitch)
        ankle = np.stack([xz[..., 0] + fwd * np.sin(hf), y + up, xz[..., 1] + fwd * np.cos(hf)], axis=-1)
        return ankle, hf, pitch

    def contacts_phase(self, foot: int) -> list[tuple[float, float]]:
        """Stance intervals of one foot in phase units (-inf / +inf for the standing ends): landing to toe-off,
        where its toe joint is planted."""
        out, start = [], -math.inf
        for _, p0, p1, _, _ in self.swings[foot]:
            out.append((start, p0))
            start = p1
        out.append((start, math.inf))
        return out

    def ankle_contacts_phase(self, foot: int) -> list[tuple[float, float]]:
        """Intervals of one foot's stances where its ankle is planted too (phase units, as
        :meth:`contacts_phase`): landing to the start of the heel rise, or to toe-off for a stance without one."""
        out, start = [], -math.inf
        for _, p0, p1, _, heel in self.swings[foot]:
            rises = heel > 0 and start > -math.inf  # as in :meth:`foot`: no heel rise before the first swing
            out.append((start, start + HEEL_RISE_FROM * (p0 - start) if rises else p0))
            start = p1
        out.append((start, math.inf))
        return out

    # whole body ----------------------------------------------------------------------------------------------
    def evaluate(self, tau: np.ndarray) -> dict[str, np.ndarray]:
        tau = np.atleast_1d(np.asarray(tau, dtype=np.float64))
        p = self.phase(tau)
        X = self.travel(p)
        h = self.heading(X)
        px, pz = self.path(X)
        walking = np.clip(np.minimum(p, self.n - p), 0.0, 1.0)  # 0 standing, 1 in full stride
        lift_y: float | np.ndarray = 0.0
        crouch: float | np.ndarray = 0.0
        q = p
        if self.pauses:
            prog = self.progress(tau)
            q = p + sum(prog)  # extended phase: the swings' and contacts' clock
            lift_y, crouch = np.zeros(p.shape), np.zeros(p.shape)
            for (k, kind, _, _, _), u in zip(self.pauses, prog, strict=True):
                walking = np.minimum(walking, np.clip(np.abs(p - k), 0.0, 1.0))
                if kind == "turn":
                    h = h + math.radians(self.prm.spot_turn_deg) * _smoothstep(u)
                    continue
                a, b = JUMP_FLIGHT
                uf = (u - a) / (b - a)
                flight = np.sin(math.pi * uf) ** 2 * ((uf > 0) & (uf < 1))
                lift_y = lift_y + self.prm.jump_height * self.prm.scale * flight
                for c0, c1 in ((a - 0.25, a), (b, b + 0.25)):  # crouch into the take-off and out of the landing
                    v = (u - c0) / (c1 - c0)
                    crouch = crouch + _JUMP_CROUCH_CM * self.prm.scale * np.sin(math.pi * v) ** 2 * ((v > 0) & (v < 1))
        roll = np.deg2rad(3.0) * np.sin(math.pi * p) * walking  # pelvic list: drops to the swing side
        feet = [self.foot(0, q), self.foot(1, q)]
        # Hip height: the highest the legs allow (99.5% reach) capped at the standing height.
        reach = 0.995 * (self.L1 + self.L2)
        R_root = axis_rotation("Y", np.rad2deg(h)) @ axis_rotation("Z", np.rad2deg(roll))
        limits = []
        for f, (ank, _, _) in enumerate(feet):
            side = 1.0 if f == 0 else -1.0
            jx = px + side * self.w * np.cos(h)
            jz = pz - side * self.w * np.sin(h)
            dh2 = (ank[..., 0] - jx) ** 2 + (ank[..., 2] - jz) ** 2
            lim = ank[..., 1] + self.drop + np.sqrt(np.maximum(reach ** 2 - dh2, 0.0))
            # The same reach limit with the hip joint where the pelvic list really puts it: the list raises the
            # swing-side joint by up to w sin(3 deg) ~ 0.47 cm, more than the 0.5% reach margin, so late in a
            # swing the leg would otherwise be stretched to the IK clamp and its knee would snap straight in one
            # frame. This term binds only then; the no-list term still binds at the knee crossings.
            off = R_root @ np.array([side * self.w, -self.drop, 0.0])  # hip joint minus root, world
            dh2 = (ank[..., 0] - px - off[..., 0]) ** 2 + (ank[..., 2] - pz - off[..., 2]) ** 2
            limits.append(np.minimum(lim, ank[..., 1] - off[..., 1] + np.sqrt(np.maximum(reach ** 2 - dh2, 0.0))))
        # A hard min (C0 with a kink where the binding leg changes); a smooth minimum would also move the knee
        # crossings (their truth is this model either way, but the samples would change for nothing).
        hip_y = np.minimum(self.ankle_h + self.drop + reach + lift_y, np.minimum(limits[0], limits[1])) - crouch
        if self.prm.limp > 0:
            lf = 0 if self.prm.limp_side == "left" else 1
            dip = np.zeros(p.shape)
            for a, b in self.contacts_phase(lf):
                a, b = max(a, 0.0), min(b, self.q_end)
                if b > a:
                    u = np.clip((q - a) / (b - a), 0.0, 1.0)
                    dip += np.sin(math.pi * u) ** 2 * ((q > a) & (q < b))
            hip_y = hip_y - 2.5 * self.prm.scale * self.prm.limp * dip * walking
        return dict(tau=tau, p=p, X=X, h=h, px=px, pz=pz, hip_y=hip_y, roll=roll, walking=walking,
                    ankles=[feet[0][0], feet[1][0]], foot_h=[feet[0][1], feet[1][1]],
                    foot_pitch=[feet[0][2], feet[1][2]])

    def root_rotation(self, ev) -> np.ndarray:
        """``R_root = R_y(h) R_z(roll)``: heading, then list about the body's own forward axis."""
        return axis_rotation("Y", np.rad2deg(ev["h"])) @ axis_rotation("Z", np.rad2deg(ev["roll"]))

    def leg_ik(self, ev, foot: int):
        """Pelvis-frame 2-link IK: (abduction, phi, kappa, psi) in radians per sample."""
        side = 1.0 if foot == 0 else -1.0
        R = self.root_rotation(ev)
        root = np.stack([ev["px"], ev["hip_y"], ev["pz"]], axis=-1)
        joint = root + R @ np.array([side * self.w, -self.drop, 0.0])
        rel = np.einsum("fba,fb->fa", R, ev["ankles"][foot] - joint)  # R^T (ankle - hip joint)
        ab = np.arctan2(rel[:, 0], -rel[:, 1])
        r = np.hypot(rel[:, 0], rel[:, 1])
        z = rel[:, 2]
        D = np.minimum(np.hypot(r, z), 0.9999 * (self.L1 + self.L2))
        L1, L2 = self.L1, self.L2
        phi = np.arctan2(z, r) + np.arccos(np.clip((L1 * L1 + D * D - L2 * L2) / (2 * L1 * D), -1.0, 1.0))
        kappa = math.pi - np.arccos(np.clip((L1 * L1 + L2 * L2 - D * D) / (2 * L1 * L2), -1.0, 1.0))
        return ab, phi, kappa, phi - kappa

    def knee_difference(self, tau) -> np.ndarray:
        """``sin(phi_L) - sin(phi_R)``: the facing-direction knee difference divided by the thigh length."""
        ev = self.evaluate(tau)
        return np.sin(self.leg_ik(ev, 0)[1]) - np.sin(self.leg_ik(ev, 1)[1])
