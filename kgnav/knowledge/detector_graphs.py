"""The knowledge graphs of AKCR-AH (Sec. 3.2.3) over a detector's classes.

The external ConceptNet graph and the initial adjacency of the internal graph; numpy / scipy only (the
learnable parts live in ``kgnav.nn``).

- :func:`load_detector_vocabulary`: the 1,600 Visual Genome detector classes of the bottom-up-attention
  Faster R-CNN (``objects_vocab.txt``: one class a line, synonyms after commas), checked.
- :func:`build_detector_graphs`: the external graph KG^E — nodes are the classes and the tails of each
  class's top-K ConceptNet facts (K = 5, AKCR-AH Sec. 6.1.2), A^E from the fact weights — and A^I's
  initial value, the ConceptNet edges between two classes. Both are symmetrised (A + Aᵀ: ConceptNet's
  facts are directed, a GCN's neighbourhoods are not), given self-loops and normalised as
  D^-1/2 (A + I) D^-1/2 (Kipf & Welling's GCN). The paper only says A^E is "pre-trained"; this
  normalisation is our reconstruction. Classes with no fact stay isolated nodes and are listed.
- :func:`map_labels`: an environment's object labels onto the classes (name, synonym, singular, then a
  Matterport3D category), the unmapped ones counted and listed.

Examples:
    >>> from kgnav.knowledge import GraphBuilder
    >>> b = GraphBuilder(); b.add("cup", "AtLocation", "kitchen", 2.0); b.add("cup", "RelatedTo", "mug", 1.0)
    >>> vocab = DetectorVocabulary(["cup", "mug", "yolk"], {})
    >>> g = build_detector_graphs(vocab, b.build(), top_k=5)
    >>> g.nodes, g.isolated
    (['cup', 'mug', 'yolk', 'kitchen'], ['yolk'])
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from kgnav.errors import DataFormatError, DataNotFound

from .labels import normalize
from .placement import GENERIC_CATEGORIES, singulars
from .store import KnowledgeGraph

__all__ = [
    "AKCR_TOP_K",
    "VG_CLASSES",
    "DetectorGraphs",
    "DetectorVocabulary",
    "LabelMap",
    "build_detector_graphs",
    "gcn_normalise",
    "load_conceptnet_dumps",
    "load_detector_vocabulary",
    "map_labels",
]

VG_CLASSES = 1600
"""AKCR-AH Sec. 3.2.3: the internal graph has the 1,600 classes the detector (VG Faster R-CNN) knows."""
AKCR_TOP_K = 5
"""AKCR-AH Sec. 6.1.2: "The value of top-K was equal to 5" (facts per class in the external graph)."""
CONCEPTNET_FILES = {
    "aloof_conceptnet56_household": ("AtLocation.csv", "UsedFor.csv", "PartOf.csv", "HasA.csv"),
    "aloof_conceptnet56_more": ("IsA.csv", "CapableOf.csv", "HasProperty.csv"),
}
"""The ConceptNet 5.6 household dumps the external graph draws facts from (shared data, knowledge/)."""


@dataclass(frozen=True)
class DetectorVocabulary:
    """A detector's classes in index order and their synonyms (alias → class name)."""

    classes: list[str]
    synonyms: Mapping[str, str]
    source: str = ""

    def index(self) -> dict[str, int]:
        """Class name or synonym → class index."""
        out = {name: k for k, name in enumerate(self.classes)}
        for alias, name in self.synonyms.items():
            out.setdefault(alias, out[name])
        return out


def load_detector_vocabulary(path: str | Path, expected: int | None = VG_CLASSES) -> DetectorVocabulary:
    """Read ``objects_vocab.txt`` (one class a line, synonyms after commas; line i is class i).

    Raises:
        DataNotFound: No such file (with where the shared copy lives).
        DataFormatError: A blank line, a name twice (file:line of the second) or not ``expected`` classes.
    """
    path = Path(path)
    if not path.is_file():
        raise DataNotFound(
            path,
            what="detector vocabulary (objects_vocab.txt)",
            fix="point at the VG 1600 vocabulary (shared data: knowledge/vg1600_bottomup)",
        )
    classes: list[str] = []
    synonyms: dict[str, str] = {}
    seen: dict[str, int] = {}
    lines = path.read_text(encoding="utf-8").split("\n")
    if lines and lines[-1] == "":
        lines.pop()  # a trailing newline ends the last line; it adds no class
    for number, line in enumerate(lines, 1):
        names = [normalize(n) for n in line.split(",") if n.strip()]
        if not names:
            raise DataFormatError("a blank line", source=str(path), line=number, fix="one class per line")
        for name in names:
            if name in seen:
                raise DataFormatError(
                    f"{name!r} again (first on line {seen[name]})",
                    source=str(path),
                    line=number,
                    fix="each class or synonym names one class",
                )
            seen[name] = number
        classes.append(names[0])
        synonyms.update({alias: names[0] for alias in names[1:]})
    if expected is not None and len(classes) != expected:
        raise DataFormatError(
            f"{len(classes)} classes",
            source=str(path),
            line=len(lines),
            fix=f"the detector vocabulary has {expected} classes (one per line)",
        )
    return DetectorVocabulary(classes, synonyms, str(path))


def load_conceptnet_dumps(root: str | Path) -> KnowledgeGraph:
    """The ConceptNet household dumps of :data:`CONCEPTNET_FILES` under ``root`` (the shared ``knowledge/``).

    Raises:
        DataNotFound: A dump is missing (naming it).
    """
    from . import load

    root = Path(root)
    files = [root / folder / name for folder, names in CONCEPTNET_FILES.items() for name in names]
    for f in files:
        if not f.is_file():
            raise DataNotFound(f, what="ConceptNet dump", fix=f"the shared data holds it under {root}")
    return load(files)


def gcn_normalise(a: sp.spmatrix | NDArray[np.floating]) -> sp.csr_matrix:
    """D^-1/2 (A + Aᵀ + I) D^-1/2 with non-negative weights (symmetrised, self-loops; Kipf & Welling 2017)."""
    m = sp.csr_matrix(a, dtype=np.float64)
    m = m + m.T + sp.identity(m.shape[0], format="csr")
    degree = np.asarray(m.sum(axis=1)).ravel()
    scale = sp.diags(1.0 / np.sqrt(degree))
    out: sp.csr_matrix = (scale @ m @ scale).tocsr()
    out.sort_indices()
    return out


@dataclass
class DetectorGraphs:
    """AKCR-AH's external graph and the internal graph's initial adjacency.

    Attributes:
        classes: The detector classes (the first ``len(classes)`` nodes).
        nodes: Node names of the external graph: the classes, then the tails of their facts.
        external: ``(N_E, N_E)`` normalised Â^E (:func:`gcn_normalise`).
        internal: ``(C, C)`` normalised initial A^I (ConceptNet edges between classes).
        matched: Classes found in ConceptNet.
        isolated: Classes in no top-K fact, their own or another class's (isolated nodes of the external graph).
        facts: Facts (top-K per class) that make the external graph's edges.
    """

    classes: list[str]
    nodes: list[str]
    external: sp.csr_matrix
    internal: NDArray[np.float32]
    matched: int
    isolated: list[str]
    facts: int = 0
    weights: dict[tuple[int, int], float] = field(default_factory=dict, repr=False)

    def report(self) -> str:
        """One line of counts, then the isolated classes."""
        c = len(self.classes)
        return (
            f"{c} classes ({self.matched} in ConceptNet), {len(self.nodes) - c} fact tails, {self.facts} facts, "
            f"{self.external.nnz} non-zeros in A_E; {len(self.isolated)} isolated classes: " + ", ".join(self.isolated)
        )


def _entity(kg: KnowledgeGraph, name: str) -> str | None:
    for form in singulars(name):
        if kg.aliases.canonical(form) in kg.entity_index:
            return form
    return None


def build_detector_graphs(vocab: DetectorVocabulary, kg: KnowledgeGraph, top_k: int = AKCR_TOP_K) -> DetectorGraphs:
    """Build KG^E (classes ∪ the tails of each class's top-K facts) and A^I's initial value from ``kg``.

    A class is looked up by its name, then its synonyms, each with its singular form. Fact weights
    become edge weights; a tail that is itself a class (by name or synonym) is that class's node.
    """
    index = vocab.index()
    names = list(vocab.classes)
    node_of = dict(index)
    c = len(names)
    ext: dict[tuple[int, int], float] = {}
    internal: dict[tuple[int, int], float] = {}
    matched, facts = 0, 0
    for k, cls in enumerate(vocab.classes):
        forms = [cls, *[a for a, n in vocab.synonyms.items() if n == cls]]
        entity = next((e for e in (_entity(kg, f) for f in forms) if e is not None), None)
        if entity is None:
            continue
        matched += 1
        top = kg.top_k(entity, top_k)
        for fact in kg.facts(entity):  # every edge to another class seeds A^I
            j = index.get(normalize(fact.tail))
            if j is not None and j != k:
                internal[(k, j)] = max(internal.get((k, j), 0.0), fact.weight)
        for fact in top:
            tail = normalize(fact.tail)
            j = node_of.get(tail)
            if j is None:
                j = node_of[tail] = len(names)
                names.append(tail)
            if j != k:
                ext[(k, j)] = max(ext.get((k, j), 0.0), fact.weight)
                facts += 1
    n = len(names)
    a_e = _sparse(ext, n)
    linked = np.zeros(n, bool)
    for i, j in ext:
        linked[i] = linked[j] = True
    isolated = [cls for k, cls in enumerate(vocab.classes) if not linked[k]]
    a_i = gcn_normalise(_sparse(internal, c)).toarray().astype(np.float32)
    return DetectorGraphs(list(vocab.classes), names, gcn_normalise(a_e), a_i, matched, isolated, facts, ext)


def _sparse(weights: Mapping[tuple[int, int], float], n: int) -> sp.csr_matrix:
    if not weights:
        return sp.csr_matrix((n, n))
    rows, cols = zip(*weights, strict=True)
    return sp.csr_matrix((np.fromiter(weights.values(), np.float64), (rows, cols)), shape=(n, n))


@dataclass(frozen=True)
class LabelMap:
    """An environment's labels on a detector's classes.

    Attributes:
        classes: ``(V,)`` class index of each label (``-1``: unmapped).
        how: Label → ``"name"``, ``"singular"`` or ``"mp3d:<category>"`` for each mapped label.
        unmapped: Labels no class matches, in vocabulary order.
    """

    classes: NDArray[np.int64]
    how: dict[str, str]
    unmapped: list[str]


def map_labels(
    labels: Sequence[str], vocab: DetectorVocabulary, categories: Mapping[str, Sequence[str]] | None = None
) -> LabelMap:
    """Each label's detector class: its name or a synonym, a singular form, then a Matterport3D category name."""
    index = vocab.index()
    out = np.full(len(labels), -1, np.int64)
    how: dict[str, str] = {}
    unmapped = []
    for i, label in enumerate(labels):
        name = normalize(label)
        forms = singulars(name)
        hit = next((f for f in forms if f in index), None)
        if hit is not None:
            out[i], how[label] = index[hit], "name" if hit == name else "singular"
            continue
        for category in (categories or {}).get(label, ()):
            cat = normalize(category)
            found = next((f for f in singulars(cat) if f in index), None) if cat not in GENERIC_CATEGORIES else None
            if found is not None:
                out[i], how[label] = index[found], f"mp3d:{category}"
                break
        else:
            unmapped.append(label)
    return LabelMap(out, how, unmapped)
