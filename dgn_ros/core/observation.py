"""One observed object instance in one camera frame: the contract between perception and the IKG.

Frames follow REP 103/105: positions are in the ``map`` frame, metres, x forward, y left, z up.
Perception fills this from RGB-D (or the simulator's ground-truth segmentation); the IKG consumes
it. The same type is carried by ``dgn_interfaces/msg/InstanceObservation``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class InstanceObservation:
    """A detection lifted to 3-D.

    Attributes:
        category: AI2-THOR object type (the EKG vocabulary), e.g. ``"Chair"``.
        score: detector confidence in [0, 1].
        bbox: ``(x_min, y_min, x_max, y_max)`` in image pixels.
        position: ``(3,)`` float64, centre of the instance in the map frame, metres.
        keypoints: ``(K, 2)`` float32 pixel coordinates of keypoints inside the box (F_int).
        descriptors: ``(K, D)`` float32 descriptors, one row per keypoint (F_int).
        stamp: observation time, seconds.
        instance_hint: ground-truth instance id when known (simulator); -1 otherwise. Never used
            by the algorithms, only by evaluation.
        appearance: colour histogram of the instance's pixels (pixel counts,
            :func:`dgn_ros.core.appearance.colour_histogram`); empty when not computed.
        surround: colour histogram of a ring around the instance's box, the instance left
            out (:func:`dgn_ros.core.appearance.surround_histogram`); empty when not computed.
        footprint: ``(k, 2)`` float32 floor points of the instance's mask, one per 0.1 m
            cell, map frame (:func:`dgn_ros.core.footprint.footprint_from_points`); empty when
            not computed (a box without a mask).
    """

    category: str
    score: float
    bbox: tuple[float, float, float, float]
    position: np.ndarray
    keypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float32))
    descriptors: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    stamp: float = 0.0
    instance_hint: int = -1
    appearance: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    surround: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    footprint: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.float32))
