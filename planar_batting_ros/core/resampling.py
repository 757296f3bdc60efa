"""Resampling schemes and weight arithmetic for particle filters (weights in log space).

Schemes are pure functions ``(weights, count, rng) -> indices`` chosen by name from
:data:`SCHEMES`.
"""

from __future__ import annotations

import numpy as np


def normalized_weights(log_weights: np.ndarray) -> np.ndarray:
    """(N,) weights summing to one, from unnormalised log weights (no underflow)."""
    w = np.exp(log_weights - log_weights.max())
    return w / w.sum()


def log_mean_exp(values: np.ndarray) -> float:
    top = values.max()
    return float(top + np.log(np.mean(np.exp(values - top))))


def systematic_resample(weights: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """Systematic resampling: one uniform offset, ``count`` evenly spaced pointers.

    Lowest variance of the standard schemes and O(N); each particle i is drawn
    ``floor(count w_i)`` or ``ceil(count w_i)`` times.
    """
    positions = (rng.random() + np.arange(count)) / count
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0  # rounding must not push the last pointer past the end
    return np.searchsorted(cumulative, positions, side="right")


def multinomial_resample(weights: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """Independent draws with probabilities ``weights`` (the textbook baseline)."""
    return rng.choice(len(weights), size=count, p=weights)


SCHEMES = {"systematic": systematic_resample, "multinomial": multinomial_resample}
