"""Time step and health figures of a DEM scene as plain numpy functions.

Imported by the Yade script (``yade_scripts/triaxial_scene.py``, numpy only, no shapeclone) and by
the tests. The stable time step follows the definition of Yade's ``GlobalStiffnessTimeStepper``
(sqrt(2)·sqrt(m/K) per body, K its summed contact stiffness), with the rotational stiffness of a
rigid body taken about its centre of mass through each contact's full branch vector: Yade 2023.02a
sums a clump's member stiffnesses about the members' own centres (``refR``), which misses the lever
arm of a contact on an elongated clump.
"""

from __future__ import annotations

import numpy as np


def contact_stiffness(normals: np.ndarray, kn: np.ndarray, ks: np.ndarray) -> np.ndarray:
    """(n, 3, 3) translational stiffness of each contact: kn·n⊗n + ks·(1 - n⊗n)."""
    n = np.asarray(normals, float).reshape(-1, 3)
    nn = n[:, :, None] * n[:, None, :]
    kn, ks = np.broadcast_to(kn, len(n))[:, None, None], np.broadcast_to(ks, len(n))[:, None, None]
    return kn * nn + ks * (np.eye(3) - nn)


def skew(r: np.ndarray) -> np.ndarray:
    """(n, 3, 3) cross-product matrices: skew(r) @ v = r × v."""
    r = np.asarray(r, float).reshape(-1, 3)
    out = np.zeros((len(r), 3, 3))
    out[:, 0, 1], out[:, 0, 2], out[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
    return out - out.transpose(0, 2, 1)


def body_critical_time_steps(
    masses: np.ndarray,
    inertia: np.ndarray,
    rotations: np.ndarray,
    body: np.ndarray,
    normals: np.ndarray,
    branches: np.ndarray,
    kn,
    ks,
) -> tuple[np.ndarray, np.ndarray]:
    """Translational and rotational critical steps sqrt(2)/ω_max of each body (inf without contacts).

    ``masses`` (B,), ``inertia`` (B, 3) principal moments in the body frame, ``rotations`` (B, 3, 3)
    body-to-world matrices; per contact end: ``body`` index, world ``normals`` and ``branches``
    (contact point - body centre). A contact's rotational stiffness is skew(r)·K·skew(r)ᵀ; ω_max² is
    the largest eigenvalue of M^-1/2·K·M^-1/2 in each body's principal frame."""
    B = len(masses)
    body = np.asarray(body, np.int64)
    Kc = contact_stiffness(normals, kn, ks)
    S = skew(branches)
    Kt, Kr = np.zeros((B, 3, 3)), np.zeros((B, 3, 3))
    np.add.at(Kt, body, Kc)
    np.add.at(Kr, body, S @ Kc @ S.transpose(0, 2, 1))
    R = np.asarray(rotations, float)
    Kr_local = R.transpose(0, 2, 1) @ Kr @ R
    scale = 1.0 / np.sqrt(np.asarray(inertia, float))
    lam_t = np.linalg.eigvalsh(Kt)[:, -1] / np.asarray(masses, float)
    lam_r = np.linalg.eigvalsh(scale[:, :, None] * Kr_local * scale[:, None, :])[:, -1]
    with np.errstate(divide="ignore"):
        return np.sqrt(2.0 / lam_t), np.sqrt(2.0 / np.maximum(lam_r, 0.0))


def kinetic_energies(masses, velocities, inertia, angular_velocities_local) -> tuple[float, float]:
    """Translational and rotational kinetic energy (angular velocities in each body's principal frame)."""
    v, w = np.asarray(velocities, float), np.asarray(angular_velocities_local, float)
    e_t = 0.5 * float(np.sum(np.asarray(masses, float) * np.sum(v * v, axis=1)))
    e_r = 0.5 * float(np.sum(np.asarray(inertia, float) * w * w))
    return e_t, e_r


def check_interval(check_every: int, servo_every: int, wall_speed: float, dt: float, d_min: float, travel: float = 0.25) -> int:
    """Steps between full health checks: at most ``check_every``, and few enough that the fastest wall
    moves at most ``travel`` of the smallest diameter between two checks (a multiple of the servo period)."""
    if wall_speed <= 0 or dt <= 0:
        return check_every
    steps = int(travel * d_min / (wall_speed * dt))
    return max(servo_every, min(check_every, servo_every * max(1, steps // servo_every)))


def escape_cause(dt: float, dt_stable: float, wall_speed: float, steps_between_checks: int, d_min: float, lengths) -> str:
    """What made grains leave the box or the box invert, naming the values: the time step, the wall
    speed, or (neither too large) a gap the grains escaped through."""
    lengths = np.asarray(lengths, float)
    what = (
        f"the box inverted (side lengths {np.round(lengths, 9).tolist()} m): the walls crossed"
        if (lengths <= 0).any()
        else "grains left the box"
    )
    per_check = wall_speed * dt * steps_between_checks
    if dt_stable > 0 and dt > dt_stable:
        return (
            f"{what}; the time step {dt:.3g} s is {dt / dt_stable:.3g} x the stable step {dt_stable:.3g} s of the contact "
            f"stiffness (rotations included): lower timestep_safety"
        )
    if per_check > 0.5 * d_min:
        return (
            f"{what}; the walls move {per_check:.3g} m ({per_check / d_min:.2g} smallest diameters) per {steps_between_checks} "
            f"steps at {wall_speed:.3g} m/s and time step {dt:.3g} s: wall speed too large, lower the inertial numbers"
        )
    return f"{what} with a stable time step ({dt:.3g} s, stable {dt_stable:.3g} s) and slow walls ({wall_speed:.3g} m/s): a gap between walls"
