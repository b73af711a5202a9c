"""Offline steering metrics, each a function of (predicted, recorded) normalised steering arrays.

Codevilla et al. (ECCV 2018, "On Offline Evaluation of Vision-based Driving Models") compared
offline metrics with closed-loop success over 45 models: MSE correlated |r| = 0.39, thresholded
relative error 0.64 and 3-class quantised accuracy 0.65. bidil-eval reports all of them.
"""

from __future__ import annotations

import numpy as np

TRE_ALPHA = 0.1          # an error counts when |pred - truth| > alpha * |truth|
STRAIGHT_BAND = 0.04     # |steering| <= this is "straight" (normalised; 1 degree at 25 degrees full scale)


def mse(pred: np.ndarray, truth: np.ndarray) -> float:
    return float(np.mean((pred - truth) ** 2))


def mae(pred: np.ndarray, truth: np.ndarray) -> float:
    return float(np.mean(np.abs(pred - truth)))


def skill(pred: np.ndarray, truth: np.ndarray) -> float:
    """1 - MSE / MSE(always 0): 0 for a model no better than driving straight, 1 for perfect."""
    base = float(np.mean(truth ** 2))
    return 1.0 - mse(pred, truth) / base if base > 0 else float("nan")


def thresholded_relative_error(pred: np.ndarray, truth: np.ndarray, alpha: float = TRE_ALPHA) -> float:
    """Fraction of frames whose error exceeds alpha times the recorded value's magnitude (lower
    is better). A frame recorded at exactly 0 counts as an error for any non-zero prediction."""
    return float(np.mean(np.abs(pred - truth) > alpha * np.abs(truth)))


def steering_class(steering: np.ndarray, band: float = STRAIGHT_BAND) -> np.ndarray:
    """-1 left, 0 straight, +1 right (normalised steering, positive to the right)."""
    return np.where(steering > band, 1, np.where(steering < -band, -1, 0))


def quantised_accuracy(pred: np.ndarray, truth: np.ndarray, band: float = STRAIGHT_BAND) -> float:
    """Fraction of frames whose left / straight / right class matches the recorded one."""
    return float(np.mean(steering_class(pred, band) == steering_class(truth, band)))


def all_metrics(pred: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    return {"mse": mse(pred, truth), "mae": mae(pred, truth), "skill": skill(pred, truth),
            "tre": thresholded_relative_error(pred, truth), "quantised_acc": quantised_accuracy(pred, truth)}
