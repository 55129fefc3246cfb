"""The active-tracking reward: one function, named weights, and the reference size it compares against."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.chase import ChaseParams, chase_height
from controllers.target_prior import TargetClass


@dataclass(frozen=True, kw_only=True)
class RewardWeights:
    """Weights of :func:`tracking_reward`'s terms (the in-view shares sum to 1: a perfect frame earns 1)."""

    size: float = 0.4  # in-view share earned by the target's size alone (scaled by the size match)
    centring: float = 0.4  # in-view share for the target's centre at the image centre
    visible: float = 0.2  # in-view share for the target's visible (unoccluded) fraction
    out_of_view: float = 1.0  # penalty per step with the target's centre outside the image
    action_rate: float = 0.05  # penalty per step on the mean squared change of the normalised action
    crash: float = 100.0  # penalty on the step the vehicle crashes
    size_tolerance: float = 2.0  # a box this many times larger or smaller than the reference has a size match of e^-1/2


@dataclass(frozen=True)
class RewardTerms:
    """One step's reward and the terms it is made of (all dimensionless)."""

    centring: float  # 1 with the target's centre at the image centre, 0 at the edge midpoints and beyond
    size_match: float  # 1 at the reference size, falling as a Gaussian in log(size / reference)
    visible: float  # visible fraction of the target, 0-1
    out_of_view: float  # 1 when the target's centre is outside the image, else 0
    action_rate: float  # mean squared change of the normalised action since the last step
    total: float  # the reward


def reference_size_px(chase: ChaseParams, target: TargetClass, focal_px: float, t: float) -> float:
    """The target's box size (largest side, px) seen from the chase position the scene asks for at time ``t`` (s).

    The classic flight stack holds the vehicle at ``standoff_distance_m``
    (``orbit_radius_m`` in orbit mode) behind the target and
    ``chase_height(t)`` above it; a target of extent ``size_m`` at that range
    spans this many pixels.
    """
    radius = chase.orbit_radius_m if chase.mode == "orbit" else chase.standoff_distance_m
    rng = math.hypot(radius, chase_height(chase, t) - target.centre_height_m)
    return focal_px * target.size_m / rng


def tracking_reward(truth_box: np.ndarray, visible: float, in_frame: bool, image_size: tuple[int, int],
                    reference_px: float, action: np.ndarray, last_action: np.ndarray,
                    weights: RewardWeights) -> RewardTerms:
    """The reward of one step, from the ground truth at the new frame and the action that led to it.

    ``r = in_frame * size_match * (w.size + w.centring * centring + w.visible * visible)
    - w.out_of_view * (not in_frame) - w.action_rate * mean((action - last_action)^2)``

    The size match multiplies every in-view term, so the reward cannot be
    gamed by hovering far away: a target seen at a quarter of the reference
    size earns at most ``exp(-2) = 0.14`` of a perfect frame however well it
    is centred, and one seen too close is penalised the same way.

    Parameters
    ----------
    truth_box : ndarray, shape (4,)
        Projected target box clipped to the image, 1-based x, y, w, h px (NaN when it does not project).
    visible : float
        Visible fraction, 0-1 (NaN counts as 0).
    in_frame : bool
        The target's centre is inside the image.
    image_size : (int, int)
        Width, height of the image ``truth_box`` is in, px.
    reference_px : float
        The wanted box size (largest side), px, in the same image (:func:`reference_size_px`).
    action, last_action : ndarray, shape (6,)
        This step's and the previous step's normalised actions.
    weights : RewardWeights
    """
    w = weights
    width, height = image_size
    box = np.asarray(truth_box, float)
    rate = float(np.mean((np.asarray(action, float) - np.asarray(last_action, float)) ** 2))
    seen = bool(in_frame) and bool(np.all(np.isfinite(box))) and box[2] > 0 and box[3] > 0
    if not seen:
        return RewardTerms(centring=0.0, size_match=0.0, visible=0.0, out_of_view=1.0, action_rate=rate,
                           total=-w.out_of_view - w.action_rate * rate)
    # offset of the box centre from the image centre, in half-widths and half-heights
    ex = (box[0] - 1 + box[2] / 2 - width / 2) / (width / 2)
    ey = (box[1] - 1 + box[3] / 2 - height / 2) / (height / 2)
    centring = max(0.0, 1.0 - math.hypot(ex, ey))
    log_ratio = math.log(max(box[2], box[3]) / reference_px) / math.log(w.size_tolerance)
    size_match = math.exp(-0.5 * log_ratio * log_ratio)
    vis = float(visible) if math.isfinite(visible) else 0.0
    total = size_match * (w.size + w.centring * centring + w.visible * vis) - w.action_rate * rate
    return RewardTerms(centring=centring, size_match=size_match, visible=vis, out_of_view=0.0, action_rate=rate,
                       total=total)
