"""Load the shipped knowledge and a ConceptNet file, query them, build the object-room matrix, export to PyG.

Run: ``python examples/query_knowledge.py [--conceptnet FILE]`` (by default the household AtLocation
dump under ``$KGNAV_DATA/knowledge``, when present).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from kgnav.knowledge import default_knowledge, load
from kgnav.knowledge.convert import to_pyg
from kgnav.knowledge.priors import object_room_prior
from kgnav.paths import data_root


def main(argv: list[str] | None = None) -> dict[str, object]:
    parser = argparse.ArgumentParser(description=__doc__)
    default = data_root() / "knowledge" / "aloof_conceptnet56_household" / "AtLocation.csv"
    parser.add_argument("--conceptnet", default=str(default))
    args = parser.parse_args(argv)

    shipped = default_knowledge()
    print(shipped)
    for fact in shipped.top_k("pillow", 3):
        print(" ", fact)

    sources: list[str | Path] = [p for p in sorted(Path(__file__).parent.parent.joinpath("knowledge").glob("*.tsv"))]
    if Path(args.conceptnet).is_file():
        sources.append(args.conceptnet)
    kg = load(sources)
    print(f"shipped + ConceptNet: {kg}")
    print("where is a sofa?", [f.tail for f in kg.top_k("sofa", 5, relation="AtLocation")])

    prior = object_room_prior(kg, rooms=["kitchen", "bedroom", "bathroom", "living room", "office"])
    for obj in ("toilet", "refrigerator", "pillow", "computer"):
        if obj in prior.objects:
            p = prior.room_given_object(obj)
            print(f"P(room | {obj}) = " + ", ".join(f"{r} {x:.2f}" for r, x in zip(prior.rooms, p, strict=True)))

    data = to_pyg(kg)
    print(f"PyG: {data}")
    return {"edges": kg.num_edges, "objects": len(prior.objects), "pyg_edges": int(data.edge_index.shape[1])}


if __name__ == "__main__":
    main()
