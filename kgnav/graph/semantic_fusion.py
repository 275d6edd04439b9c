"""HSPNav's Bayesian semantic fusion (Alg. 1): two top-k (label, confidence) sets of one map cell into one.

Each observation of a point (a map cell) is a small set of labels with confidences summing to at most 1;
the mass left over, ``others = 1 − Σ conf``, stands for every label not listed. Alg. 1 gives each label
missing from one set the confidence ``α × others`` of that set (then takes it from ``others``), multiplies
the two sets label by label and orders the result by confidence (α = 0.8, HSPNav Sec. IV-A).

Taken literally the product is never renormalised, so agreeing observations *lower* a label's
confidence: a label seen the same way six times at 0.7 decays to 0.7^6 = 0.118. A Bayesian fusion of two
independent observations is the normalised product: P(l) ∝ P1(l) P2(l) over all K classes, where a set's
left-over mass is spread evenly over the classes it does not name (after Alg. 1's completion, both sets
name the union U, so each other class has others_i / (K − |U|) and together they contribute
others1 × others2 / (K − |U|)), all divided by the sum. That is our reconstruction and the default
(``renormalise=True``, K = 40 as HSPNav's segmenter, Sec. IV-A): agreeing observations raise a label
toward 1 whenever it is more likely than any class the set leaves unnamed, disagreeing ones lower it.
``renormalise=False`` is the literal algorithm. Both keep the
``k`` most confident labels (3 here: the top-3 per cell of kgnav's maps); the rest returns to ``others``.
Two certain, contradictory sets (each with no mass left and no label in common) have a zero product;
they fuse to their mean instead.

Examples:
    >>> labels, conf = bayesian_fusion((["bed"], [0.7]), (["bed"], [0.7]))
    >>> labels, [round(c, 3) for c in conf]
    (['bed'], [0.995])
    >>> bayesian_fusion((["bed"], [0.7]), (["bed"], [0.7]), renormalise=False)[1]
    [0.48999999999999994]
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from kgnav.errors import DataFormatError

__all__ = ["HSPNAV_ALPHA", "HSPNAV_CLASSES", "SEMANTIC_TOP_K", "bayesian_fusion", "check_semantic_set"]

HSPNAV_CLASSES = 40
"""HSPNav Sec. IV-A: ACNet segments "40 object categories" (K, the classes a left-over mass spreads over)."""
HSPNAV_ALPHA = 0.8
"""HSPNav Sec. IV-A: "The threshold for Bayesian semantic fusion in Algorithm 1 is set to α = 0.8"."""
SEMANTIC_TOP_K = 3
"""Labels kept per map cell (kgnav's maps store the top 3 with their confidences)."""
TOLERANCE = 1e-6

SemanticSet = tuple[Sequence[str], Sequence[float]]


def check_semantic_set(labels: Sequence[str], conf: Sequence[float], what: str = "semantic set") -> None:
    """Raise :class:`~kgnav.errors.DataFormatError` unless ``conf`` is a valid set.

    Valid: finite confidences in [0, 1], one per distinct label, summing to at most 1.
    """
    if len(labels) != len(conf):
        raise DataFormatError(
            f"{len(labels)} labels, {len(conf)} confidences", source=what, fix="one confidence per label"
        )
    if len(set(labels)) != len(labels):
        raise DataFormatError(f"labels {list(labels)} repeat", source=what, fix="each label once per set")
    for label, c in zip(labels, conf, strict=True):
        if not math.isfinite(c) or not 0.0 <= c <= 1.0:
            raise DataFormatError(f"confidence {c} of {label!r}", source=what, fix="confidences lie in [0, 1]")
    if sum(conf) > 1.0 + TOLERANCE:
        raise DataFormatError(
            f"confidences sum to {sum(conf):.4f}",
            source=what,
            fix="a set's confidences sum to at most 1 (the rest is 'others')",
        )


def _complete(own: dict[str, float], other: dict[str, float], alpha: float) -> tuple[dict[str, float], float]:
    """Alg. 1 lines 10-17: give ``own`` each label only ``other`` has, α × what is left, taken from what is left."""
    out = dict(own)
    rest = max(0.0, 1.0 - sum(own.values()))
    for label in other:
        if label not in out:
            out[label] = alpha * rest
            rest -= out[label]
    return out, rest


def bayesian_fusion(
    p1: SemanticSet,
    p2: SemanticSet,
    alpha: float = HSPNAV_ALPHA,
    k: int = SEMANTIC_TOP_K,
    renormalise: bool = True,
    classes: int = HSPNAV_CLASSES,
) -> tuple[list[str], list[float]]:
    """HSPNav Alg. 1 on two ``(labels, confidences)`` sets; see the module docstring.

    Args:
        p1: One observation of a cell: labels and their confidences.
        p2: The other.
        alpha: α of lines 12 and 16.
        k: Labels kept.
        renormalise: Our Bayesian reading (True) or the literal product (False).
        classes: K, the classes a set's left-over mass stands for (renormalised reading only).

    Returns:
        At most ``k`` labels, most confident first (ties by label), and their confidences.

    Raises:
        DataFormatError: A set with confidences outside [0, 1], summing above 1, NaN, or repeated labels.
    """
    check_semantic_set(*p1, what="semantic set 1")
    check_semantic_set(*p2, what="semantic set 2")
    a = dict(zip(p1[0], map(float, p1[1]), strict=True))
    b = dict(zip(p2[0], map(float, p2[1]), strict=True))
    a_full, rest_a = _complete(a, b, alpha)
    b_full, rest_b = _complete(b, a, alpha)
    fused = {label: a_full[label] * b_full[label] for label in a_full}  # line 18: P1 × P2 per label
    if renormalise:
        unnamed = classes - len(fused)
        total = sum(fused.values()) + (rest_a * rest_b / unnamed if unnamed > 0 else 0.0)
        if total <= 0.0:  # two certain, contradictory observations: no product survives
            fused = {label: 0.5 * (a.get(label, 0.0) + b.get(label, 0.0)) for label in a_full}
        else:
            fused = {label: v / total for label, v in fused.items()}
    ranked = sorted(fused.items(), key=lambda item: (-item[1], item[0]))[:k]
    ranked = [(label, v) for label, v in ranked if v > 0.0]
    return [label for label, _ in ranked], [v for _, v in ranked]
