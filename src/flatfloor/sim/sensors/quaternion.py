"""Unit quaternions ``[w, x, y, z]`` for rotations about z: how mocap orientation noise is applied."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["quaternion_z", "quaternion_multiply", "quaternion_yaw", "compose_yaw"]


def quaternion_z(angle: float | np.ndarray) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` of a rotation by ``angle`` (rad) about z; shape (..., 4)."""
    half = 0.5 * np.asarray(angle, dtype=float)
    zeros = np.zeros_like(half)
    return np.stack([np.cos(half), zeros, zeros, np.sin(half)], axis=-1)


def quaternion_multiply(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Hamilton product ``q * r`` of quaternions ``[w, x, y, z]`` (shapes broadcast, (..., 4))."""
    w1, x1, y1, z1 = np.moveaxis(np.asarray(q, float), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(r, float), -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quaternion_yaw(q: np.ndarray) -> np.ndarray:
    """Yaw angle (rad, in [-pi, pi)) of quaternions ``[w, x, y, z]`` that rotate about z."""
    q = np.asarray(q, float)
    yaw = 2.0 * np.arctan2(q[..., 3], q[..., 0])
    return (yaw + np.pi) % (2.0 * np.pi) - np.pi


def compose_yaw(theta: float, noise_angle: float) -> float:
    """Yaw of ``q(theta) * q(noise_angle)`` for rotations about z, wrapped to [-pi, pi).

    The scalar form of :func:`quaternion_multiply` for two z-rotations (the measurement
    hot path runs at the mocap rate, where numpy's per-call overhead would dominate).
    """
    ca, sa = math.cos(0.5 * theta), math.sin(0.5 * theta)
    cb, sb = math.cos(0.5 * noise_angle), math.sin(0.5 * noise_angle)
    w = ca * cb - sa * sb
    z = ca * sb + sa * cb
    yaw = 2.0 * math.atan2(z, w)
    return (yaw + math.pi) % (2.0 * math.pi) - math.pi
