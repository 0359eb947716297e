"""How sure a Q-function is of its choice: softmax confidence, Q-margin, action certainty (docs/design.md#metrics).

One definition for evaluation, validation and the robot runtime (numpy only). Softmax at
temperature 1 on the reward's scale; the normaliser is an exactly rounded sum (``math.fsum``),
so the same Q-values in another order give the same confidence to the last bit.
"""

from __future__ import annotations

import math

import numpy as np


def softmax(q: np.ndarray) -> np.ndarray:
    p = np.exp(np.asarray(q, dtype=np.float64) - np.max(q))
    return p / math.fsum(p)


def confidence_and_margin(q: np.ndarray, action: int) -> tuple[float, float]:
    """Softmax probability of ``action`` and the Q-margin (best minus second-best Q)."""
    q64 = np.asarray(q, dtype=np.float64)
    values = q64.tolist() if q64.ndim == 1 else []
    if len(values) < 2 or any(v != v for v in values):  # NaN (or no second Q): numpy's own ordering
        top2 = np.partition(q64, -2)[-2:]
        return float(softmax(q)[action]), float(top2[1] - top2[0])
    # The robot's every decision comes here: the same numbers as above, in plain Python where
    # numpy's per-call cost would dominate 8 values (one np.exp of the same array, the same
    # exactly rounded sum, one IEEE division; the two largest by sorting).
    p = np.exp(q64 - max(values))
    second, best = sorted(values)[-2:]
    return float(p[action]) / math.fsum(p.tolist()), best - second


def decision_confidence(q: np.ndarray, action: int) -> tuple[float, float, float]:
    """Softmax confidence at ``action``, Q-margin, and action certainty 1 - H(softmax) / log(n).

    Evaluation asks this once per distinct decision (thousands per run), so it spends no numpy
    call it can spare: the same operations as :func:`decision_confidence_reference` on the
    same values (the normaliser from a list of the same floats, the two largest values from a
    sort when they differ), hence the same bits (tested).
    """
    p, margin, certainty = decision_confidences(q)
    return p[action], margin, certainty


def decision_confidences(q: np.ndarray) -> tuple[list[float], float, float]:
    """:func:`decision_confidence` for every action at once: the softmax probabilities, the
    Q-margin and the certainty (the last two do not depend on the action)."""
    q = np.asarray(q, dtype=np.float64)
    best = q.max()
    e = np.exp(q - best)
    p = e / math.fsum(e.tolist())
    top = sorted(q.tolist())[-2:] if q.size >= 2 and best == best else []  # (no NaN: max is NaN with one)
    if len(top) == 2 and top[0] < top[1]:  # two distinct largest values: the sort's are partition's
        margin = top[1] - top[0]
    else:  # equal (the sign of a zero difference is partition's), NaN, or a single value
        top2 = np.partition(q, -2)[-2:]
        margin = float(top2[1] - top2[0])
    entropy = -float((p * np.log(np.maximum(p, 1e-300))).sum())
    return p.tolist(), margin, 1.0 - entropy / math.log(len(p))


def decision_confidences_of_rows(q: np.ndarray) -> tuple[list[list[float]], list[float], list[float]]:
    """:func:`decision_confidences` of each row of ``q`` (m, n): the same bits (tested), with the
    elementwise numpy operations made once over the rows (each value rounded alike however many
    rows an array holds) and each row's exactly rounded sum and sort as for one row."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] < 2:
        raise ValueError(f"q: must be (rows, actions >= 2) (got shape {q.shape})")
    best = q.max(axis=1)
    e = np.exp(q - best[:, None])
    p = e / np.array([math.fsum(row) for row in e.tolist()])[:, None]
    entropy = (p * np.log(np.maximum(p, 1e-300))).sum(axis=1).tolist()
    log_n = math.log(q.shape[1])
    margins = []
    for k, (values, top_value) in enumerate(zip(q.tolist(), best.tolist())):
        top = sorted(values)[-2:] if top_value == top_value else []
        if len(top) == 2 and top[0] < top[1]:
            margins.append(top[1] - top[0])
        else:  # equal (the sign of a zero difference is partition's) or NaN: as for one row
            top2 = np.partition(q[k], -2)[-2:]
            margins.append(float(top2[1] - top2[0]))
    return p.tolist(), margins, [1.0 - (-h) / log_n for h in entropy]


def decision_confidence_reference(q: np.ndarray, action: int) -> tuple[float, float, float]:
    """The readable form of :func:`decision_confidence` (the same three values, to the bit)."""
    p = softmax(q)
    top2 = np.partition(np.asarray(q, dtype=np.float64), -2)[-2:]
    entropy = -float(np.sum(p * np.log(np.clip(p, 1e-300, None))))
    return float(p[action]), float(top2[1] - top2[0]), 1.0 - entropy / math.log(len(p))
