"""f^ as a CasADi expression: the victim's next state through the learned model.

``to_casadi(model)`` builds, from an :class:`AvoidanceModel`:

* ``q_out(pose, vel, p_a)``: the RBF expansion on the smooth feature map (angles through sin/cos
  of unit vectors, no atan2), equal to ``model.predict``;
* ``gate(pose, p_a)``: smooth membership of p_a in the learned detection sector, the product of
  three sigmoids of signed distances (to the circle of radius D^ and to the two boundary rays;
  for a full circle, the first alone);
* ``step(pose, vel, p_a) -> (next_pose, next_vel)``: one sensor period ahead. Inside the sector
  the learned Q_out drives the victim (it turns by ``delta_theta`` and moves ``delta_s`` along
  ``theta + CHORD_FACTOR * delta_theta``); outside, it blends into plain go-to-goal motion
  toward p^_g at the current speed, turning toward the goal by at most the largest heading
  change the data showed (``model.turn_limit_``, smoothly saturated with tanh).

``pose = [x, y, theta]``, ``vel = [v, omega, a]`` (speed, turn rate, the speed's acceleration),
``p_a = [x, y]``; lengths in the scenario unit, angles in rad.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpcattack.geometry import ray_sector
from mpcattack.model.avoidance import AvoidanceModel, RBFExpansion
from mpcattack.model.features import CHORD_FACTOR


@dataclass(frozen=True)
class Surrogate:
    step: ca.Function
    q_out: ca.Function
    gate: ca.Function
    n_centres: int  # kernel centres over all outputs


def _expansion(e: RBFExpansion, x: ca.SX) -> ca.SX:
    scaled = e.centres * e.scale  # (m, f)
    d2 = ca.dot(ca.DM(e.scale), x**2) - 2 * ca.mtimes(ca.DM(scaled), x) + ca.DM(
        (e.centres**2 * e.scale).sum(axis=1)
    )
    return ca.dot(ca.DM(e.coef), ca.exp(-d2)) + e.bias


def _features(pose, vel, p_a, goal):
    h = ca.vertcat(ca.cos(pose[2]), ca.sin(pose[2]))
    g = goal - pose[:2]
    g = g / ca.sqrt(ca.dot(g, g) + 1e-12)
    r = p_a - pose[:2]
    dist = ca.sqrt(ca.dot(r, r) + 1e-12)
    rhat = r / dist
    sin_dev, cos_dev = h[1] * g[0] - h[0] * g[1], ca.dot(h, g)
    sin_brg, cos_brg = rhat[1] * h[0] - rhat[0] * h[1], ca.dot(rhat, h)
    sin_goal_brg = sin_brg * cos_dev + cos_brg * sin_dev  # sin(phi_r + theta')
    cos_goal_brg = cos_brg * cos_dev - sin_brg * sin_dev
    x = ca.vertcat(sin_dev, cos_dev, vel[0], vel[1], vel[2], dist, sin_brg, cos_brg,
                   sin_goal_brg, cos_goal_brg)  # FEATURES
    return x, h, g, r, dist


def _equivalent_attacker(pose: ca.SX, obstacle: NDArray[np.float64],
                         attacker_radius: float) -> ca.SX:
    """The attacker position at which f^ sees a static obstacle ``[x, y, radius]``: on the
    obstacle's bearing, as far from the victim as the obstacle's near edge would be if it had
    the attacker's radius (f^ was learned against the attacker's body)."""
    o = ca.DM(obstacle[:2])
    r = o - pose[:2]
    centre = ca.sqrt(ca.dot(r, r) + 1e-12)
    edge = ca.fmax(centre - (float(obstacle[2]) - attacker_radius), 1e-3 * centre)
    return pose[:2] + r * edge / centre


def compose(theta: Any, base: tuple[Any, Any, Any],
            impacts: list[tuple[tuple[Any, Any, Any], tuple[Any, Any, Any]]],
            kinematics: str) -> tuple[Any, Any, Any]:
    """The composite impact of several perceived obstacles (Section IV of the paper: the
    victim adds up their impacts). Each motion is a ``(delta_s, delta_theta, course)`` over one
    sensor period (``course``: the displacement's direction relative to ``theta``). ``base`` is
    the victim's motion with the attacker alone; each impact is a pair ``(with, without)``: the
    motion with one more obstacle as if it were the only one, and with none. Returns the
    composite ``(delta_s, delta_theta, direction)``, ``direction`` absolute.

    A holonomic victim's impacts add as displacement vectors (a potential field sums its
    forces); a unicycle's as increments of its distance, heading change and course. CasADi
    expressions or floats.
    """
    if kinematics == "holonomic":
        def vector(motion: tuple[Any, Any, Any]) -> Any:
            return motion[0] * ca.vertcat(ca.cos(theta + motion[2]), ca.sin(theta + motion[2]))

        disp = vector(base)
        for with_, without in impacts:
            disp = disp + vector(with_) - vector(without)
        h = ca.vertcat(ca.cos(theta), ca.sin(theta))
        turn = ca.atan2(h[0] * disp[1] - h[1] * disp[0], h[0] * disp[0] + h[1] * disp[1])
        return ca.sqrt(ca.dot(disp, disp) + 1e-12), turn, theta + turn
    ds, turn, course = (base[i] + sum(w[i] - wo[i] for w, wo in impacts) for i in range(3))
    return ds, turn, theta + course


def to_casadi(model: AvoidanceModel, sharpness: float = 20.0,
              statics: ArrayLike | None = None, attacker_radius: float = 0.0,
              max_speed: float | None = None) -> Surrogate:
    """CasADi functions of the learned model; ``sharpness`` = D^ / (sigmoid width).

    The gate is a product of half-plane sigmoids, which describes sectors up to 180 deg. An
    inferred sector wider than that (a true half-plane sector estimated a few degrees wide) is
    gated as the half-plane centred on it: slightly conservative for the planner, never wrong
    about the side. A full circle (a holonomic victim's default) is gated by distance alone.

    ``statics`` (m, 3): static obstacles ``x, y, radius`` the victim also reacts to. ``step``
    then predicts the composite impact (:func:`compose`) of the attacker and each static
    obstacle: each obstacle is read through f^ as an attacker of ``attacker_radius`` at the
    same clearance, its impact is f^ there minus f^ with it at D^ on the same bearing, gated
    by the sector; ``q_out`` and ``gate`` stay the attacker's alone.

    ``max_speed`` (length/s): the victim's top speed as re-estimated during an attack (a
    victim that changed, ``planners.mismatch``); the predicted step is capped at
    ``max_speed T~``. None: as f^ has it.
    """
    needed = ("detection_radius", "detection_angle", "goal", "sensor_period")
    missing = [name for name in needed if getattr(model, name) is None]
    if missing:
        raise ValueError(f"model: needs {', '.join(missing)} for the surrogate")
    rays = ray_sector(model.detection_angle)
    D, T = float(model.detection_radius), float(model.sensor_period)
    goal = ca.DM(model.goal)
    pose, vel, p_a = ca.SX.sym("pose", 3), ca.SX.sym("vel", 3), ca.SX.sym("p_a", 2)
    k = sharpness / D

    def react(point: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
        """Q_out of f^ and the sector gate, for an obstacle at ``point``, and the heading and
        goal unit vectors."""
        x, h, g, r, dist = _features(pose, vel, point, goal)
        q = ca.vertcat(*[_expansion(e, x) for e in model.expansions_])
        gate = 1 / (1 + ca.exp(-k * (D - dist)))
        if rays is not None:
            lo, hi = rays
            ray_hi = ca.vertcat(ca.cos(pose[2] + hi), ca.sin(pose[2] + hi))
            ray_lo = ca.vertcat(ca.cos(pose[2] + lo), ca.sin(pose[2] + lo))
            inside_hi = ray_hi[0] * r[1] - ray_hi[1] * r[0]  # > 0 right of the upper ray
            inside_lo = ray_lo[0] * r[1] - ray_lo[1] * r[0]  # > 0 left of the lower ray
            gate = gate * 1 / (1 + ca.exp(k * inside_hi)) * 1 / (1 + ca.exp(-k * inside_lo))
        return q, gate, r, h, g

    # h and g are the attacker's feature nodes: one expression graph, so its derivatives (the
    # NLP's) sum in the same order whatever else is composed
    q, gate, _, h, g = react(p_a)
    free_turn = ca.atan2(h[0] * g[1] - h[1] * g[0], ca.dot(h, g))  # cut only when facing away
    if model.turn_limit_:
        free_turn = model.turn_limit_ * ca.tanh(free_turn / model.turn_limit_)

    chord = CHORD_FACTOR[model.kinematics]

    def gated(q: ca.SX, gate: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(delta_s, delta_theta, course): f^ inside the sector, go-to-goal outside."""
        return (gate * q[0] + (1 - gate) * vel[0] * T, gate * q[1] + (1 - gate) * free_turn,
                chord * gate * q[1] + (1 - gate) * free_turn)

    ds, turn, course = gated(q, gate)
    obstacles = np.asarray(statics if statics is not None else [], dtype=float).reshape(-1, 3)
    if len(obstacles):
        impacts = []
        for o in obstacles:
            q_o, gate_o, r_o, _, _ = react(_equivalent_attacker(pose, o, attacker_radius))
            # the motion without it: f^ with the obstacle moved out to D^ on its bearing, where
            # it leaves the detection area (f^'s own reading of the victim's momentum, not the
            # go-to-goal rule, which would add their difference once per obstacle)
            edge = pose[:2] + r_o * D / ca.sqrt(ca.dot(r_o, r_o) + 1e-12)
            impacts.append((gated(q_o, gate_o), gated(react(edge)[0], gate_o)))
        ds, turn, direction = compose(pose[2], (ds, turn, course), impacts, model.kinematics)
    else:  # pose[2] + course, added term by term (the same graph, so the same derivatives)
        direction = pose[2] + chord * gate * q[1] + (1 - gate) * free_turn
    if max_speed is not None:
        ds = ca.fmin(ds, max_speed * T)
    unit = ca.vertcat(ca.cos(direction), ca.sin(direction))
    next_pose = ca.vertcat(pose[:2] + ds * unit, pose[2] + turn)
    next_vel = ca.vertcat(ds / T, turn / T, (ds / T - vel[0]) / T)
    args, names = [pose, vel, p_a], ["pose", "vel", "p_a"]
    return Surrogate(
        step=ca.Function(
            "victim_step", args, [next_pose, next_vel], names, ["next_pose", "next_vel"]
        ),
        q_out=ca.Function("q_out", args, [q], names, ["q_out"]),
        gate=ca.Function("gate", [pose, p_a], [gate], ["pose", "p_a"], ["gate"]),
        n_centres=sum(len(e.coef) for e in model.expansions_),
    )
