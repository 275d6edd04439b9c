"""Knowledge store: load time, peak memory and query latency, kgnav vs rdflib, pyoxigraph and networkx.

Two datasets, each written once in every system's natural input format (ConceptNet dump for kgnav,
N-Triples for rdflib and pyoxigraph, TSV for networkx), the same triples in all:

- ``synthetic``: N triples (default 1M) over Zipf-like degrees (a few hubs with tens of thousands of
  facts), 8 relations, weights in [0.5, 5].
- ``household``: the real ConceptNet household dumps in ``$KGNAV_DATA/knowledge`` (about 41k facts).

Each system loads in its own fresh process (peak RSS = that process's VmHWM). Weights: kgnav and
networkx keep them on the edge; the RDF stores get one extra triple per edge,
``<urn:kgnav:edge:h.r.t> <urn:kgnav:weight> w`` (so they hold 2N triples), which their top-5 queries join.
Queries on a typical entity (median out-degree) and on the hub (largest out-degree): facts by relation,
top-5 by weight, 2-hop neighbourhood (either direction); median microseconds over repeats (capped at
about 2 s per query; a query slower than 0.5 s is timed once). Each system's process gets
``--worker-timeout`` seconds; queries still unfinished then (SPARQL 2-hop on large graphs) show nan.
Peak memory is read right after loading, before the queries run.

Also: a 3.4M-edge ConceptNet-format dump loaded by kgnav (with and without provenance), reopening the
saved store, and the whole-process ``kgnav kg load`` (which must not import torch).

Run: ``python benchmarks/bench_knowledge.py [--triples 1000000] [--skip-rdflib]``
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import table

from kgnav.paths import data_root

RELATIONS = ["RelatedTo", "IsA", "AtLocation", "UsedFor", "PartOf", "HasA", "CapableOf", "Synonym"]


# ---------------------------------------------------------------------------------------- datasets
def synthetic(n: int, seed: int) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    n_ent = max(1000, n // 3)
    ranks = np.arange(1, n_ent + 1, dtype=np.float64)
    p = ranks**-1.1 / np.sum(ranks**-1.1)  # Zipf-like: P(rank k) ∝ k^-1.1, the hub holds ~7% of facts
    heads = rng.choice(n_ent, size=n, p=p)
    tails = rng.integers(0, n_ent, n)
    rels = rng.integers(0, len(RELATIONS), n)
    weights = np.round(rng.uniform(0.5, 5.0, n), 3)
    names = [f"concept_{i}" for i in range(n_ent)]
    return names, heads, rels, tails, weights


def write_formats(
    out: Path, names: list[str], h: np.ndarray, r: np.ndarray, t: np.ndarray, w: np.ndarray
) -> dict[str, Path]:
    """The same triples as a ConceptNet dump, N-Triples (+ weight triples) and a TSV."""
    paths = {"dump": out / "dump.csv", "nt": out / "triples.nt", "tsv": out / "triples.tsv"}
    with paths["dump"].open("w") as dump, paths["nt"].open("w") as nt, paths["tsv"].open("w") as tsv:
        for hi, ri, ti, wi in zip(h.tolist(), r.tolist(), t.tolist(), w.tolist(), strict=True):
            a, rel, b = names[hi], RELATIONS[ri], names[ti]
            dump.write(
                f"/a/[/r/{rel}/,/c/en/{a}/,/c/en/{b}/]\t/r/{rel}\t/c/en/{a}\t/c/en/{b}\t"
                f'{{"dataset": "/d/synthetic", "license": "cc:by/4.0", "sources": [{{"contributor": "/s/bench"}}], '
                f'"weight": {wi}}}\n'
            )
            nt.write(
                f"<urn:kgnav:e:{a}> <urn:kgnav:r:{rel}> <urn:kgnav:e:{b}> .\n"
                f'<urn:kgnav:edge:{a}.{rel}.{b}> <urn:kgnav:weight> "{wi}"^^<http://www.w3.org/2001/XMLSchema#double> .\n'
            )
            tsv.write(f"{a}\t{rel}\t{b}\t{wi}\n")
    return paths


def household(out: Path) -> dict[str, Path] | None:
    folder = data_root() / "knowledge" / "aloof_conceptnet56_household"
    if not folder.exists():
        return None
    from kgnav.knowledge import load

    kg = load(sorted(folder.glob("*.csv")), provenance=False)
    safe = [re.sub(r"[^A-Za-z0-9]", "_", e) for e in kg.entities]
    paths = write_formats(out, safe, kg.head, kg.rel, kg.tail, kg.weight)
    global RELATIONS
    RELATIONS = kg.relations
    return paths


# ---------------------------------------------------------------------------------------- workers
WORKER = r"""
import json, re, statistics, sys, time
system, path, typical, hub, rel, repeats = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5], int(sys.argv[6])
def timed(fn):
    t = time.perf_counter(); fn(); first = time.perf_counter() - t  # warm
    if first > 0.5:
        return first * 1e6  # slow queries: one timing is enough
    out = []
    while len(out) < repeats and (len(out) < 3 or sum(out) < 2.0):  # at most ~2 s per query
        t = time.perf_counter(); fn(); out.append(time.perf_counter() - t)
    return statistics.median(out) * 1e6
def sparql_queries(term):
    pre = "PREFIX kge: <urn:kgnav:e:> PREFIX kgr: <urn:kgnav:r:> PREFIX kg: <urn:kgnav:> "
    qrel = pre + f"SELECT ?o WHERE {{ kge:{term} kgr:{rel} ?o }}"
    qtop = pre + (f"SELECT ?o ?w WHERE {{ kge:{term} ?p ?o . BIND(IRI(CONCAT('urn:kgnav:edge:{term}.', "
                  f"STRAFTER(STR(?p), 'urn:kgnav:r:'), '.', STRAFTER(STR(?o), 'urn:kgnav:e:'))) AS ?e) "
                  f"?e kg:weight ?w }} ORDER BY DESC(?w) LIMIT 5")
    q2 = pre + f"SELECT DISTINCT ?v WHERE {{ {{ kge:{term} ?a ?m }} UNION {{ ?m ?a kge:{term} }} {{ ?m ?b ?v }} UNION {{ ?v ?b ?m }} }}"
    return qrel, qtop, q2
t0 = time.perf_counter()
if system == "kgnav":
    typical, hub = typical.replace("_", " "), hub.replace("_", " ")  # kgnav's labels use spaces
    from kgnav.knowledge import load
    kg = load(path, provenance=False)
    load_s = time.perf_counter() - t0
    def q(term):
        return {"rel": lambda: kg.facts(term, relation=rel), "top5": lambda: kg.top_k(term, 5),
                "2hop": lambda: kg.neighborhood(term, 2)}
elif system == "rdflib":
    import rdflib
    g = rdflib.Graph(); g.parse(path, format="nt")
    load_s = time.perf_counter() - t0
    E, R, W = "urn:kgnav:e:", "urn:kgnav:r:", rdflib.URIRef("urn:kgnav:weight")
    def q(term):
        s = rdflib.URIRef(E + term); p = rdflib.URIRef(R + rel)
        if True:
            def top5():
                rows = [(float(g.value(rdflib.URIRef(f"urn:kgnav:edge:{term}.{str(pp)[len(R):]}.{str(o)[len(E):]}"), W)), o)
                        for _, pp, o in g.triples((s, None, None))]
                return sorted(rows, reverse=True)[:5]
            def hop2():
                one = {o for _, _, o in g.triples((s, None, None))} | {x for x, _, _ in g.triples((None, None, s))}
                two = set(one)
                for v in one:
                    two |= {o for _, _, o in g.triples((v, None, None))} | {x for x, _, _ in g.triples((None, None, v))}
                return two
            api = {"rel": lambda: list(g.triples((s, p, None))), "top5": top5, "2hop": hop2}
        qrel, qtop, q2 = sparql_queries(term)
        sparql = {"sparql_rel": lambda: list(g.query(qrel)), "sparql_top5": lambda: list(g.query(qtop)),
                  "sparql_2hop": lambda: list(g.query(q2))}
        return {**api, **sparql}
elif system == "pyoxigraph":
    import pyoxigraph as ox
    store = ox.Store()
    store.bulk_load(path=path, format=ox.RdfFormat.N_TRIPLES)
    load_s = time.perf_counter() - t0
    def q(term):
        qrel, qtop, q2 = sparql_queries(term)
        return {k: (lambda s=s: list(store.query(s))) for k, s in (("rel", qrel), ("top5", qtop), ("2hop", q2))}
elif system == "networkx":
    import networkx as nx
    g = nx.MultiDiGraph()
    with open(path) as fh:
        for line in fh:
            a, r, b, w = line.rstrip("\n").split("\t")
            g.add_edge(a, b, key=r, weight=float(w))
    load_s = time.perf_counter() - t0
    def q(term):
        def by_rel():
            return [v for _, v, k in g.out_edges(term, keys=True) if k == rel]
        def top5():
            return sorted(((d["weight"], v) for _, v, d in g.out_edges(term, data=True)), reverse=True)[:5]
        def hop2():
            und = set(g.successors(term)) | set(g.predecessors(term))
            out = set(und)
            for v in und:
                out |= set(g.successors(v)) | set(g.predecessors(v))
            return out
        return {"rel": by_rel, "top5": top5, "2hop": hop2}
def emit(key, value):
    print(json.dumps({key: value}), flush=True)
emit("load_s", load_s)
hwm = re.search(r"VmHWM:\s+(\d+)", open("/proc/self/status").read()).group(1)
emit("peak_mib", int(hwm) / 1024)  # after loading, before the queries allocate anything
queries = [(label, name, fn) for label, term in (("typical", typical), ("hub", hub)) for name, fn in q(term).items()]
queries.sort(key=lambda x: ("2hop" in x[1], "sparql" in x[1], x[0] == "hub"))  # the slowest last
for label, name, fn in queries:
    if name.startswith("sparql") and system == "rdflib":
        repeats = max(1, repeats // 10)
    emit(f"{label}_{name}_us", timed(fn))
"""


def run_worker(
    system: str, path: Path, typical: str, hub: str, rel: str, repeats: int, timeout: float
) -> dict[str, float]:
    """One system in a fresh process; measurements that did not finish within ``timeout`` are nan."""
    cmd = [sys.executable, "-c", WORKER, system, str(path), typical, hub, rel, str(repeats)]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env, timeout=timeout)
        if proc.returncode:
            raise SystemExit(f"{system} failed:\n{proc.stderr[-2000:]}")
        out = proc.stdout
    except subprocess.TimeoutExpired as err:
        out = err.stdout.decode() if isinstance(err.stdout, bytes) else (err.stdout or "")
    res: dict[str, float] = {}
    for line in out.splitlines():
        res.update(json.loads(line))
    return res


def compare(name: str, paths: dict[str, Path], heads: np.ndarray, names: list[str], args: argparse.Namespace) -> None:
    degree = np.bincount(heads)
    hub = names[int(np.argmax(degree))]
    nonzero = np.flatnonzero(degree)
    typical = names[int(nonzero[np.argsort(degree[nonzero])[len(nonzero) // 2]])]
    rel = RELATIONS[0] if name == "synthetic" else "AtLocation"
    systems = [("kgnav", paths["dump"]), ("networkx", paths["tsv"])]
    try:
        import pyoxigraph  # noqa: F401

        systems.append(("pyoxigraph", paths["nt"]))
    except ImportError:
        print("pyoxigraph not installed (pip install 'kgnav[kg]'): skipped")
    if not args.skip_rdflib:
        systems.append(("rdflib", paths["nt"]))
    results = {}
    for system, path in systems:
        repeats = args.repeats if system in ("kgnav", "networkx") else max(3, args.repeats // 10)
        results[system] = run_worker(system, path, typical, hub, rel, repeats, args.worker_timeout)
        print(f"  {name}: {system} done ({results[system].get('load_s', float('nan')):.1f} s load)", file=sys.stderr)
    if "rdflib" in results:  # one load, two query APIs
        both = results.pop("rdflib")
        results["rdflib (triple API)"] = {k: v for k, v in both.items() if "sparql" not in k}
        results["rdflib (SPARQL)"] = {
            k.replace("sparql_", ""): v for k, v in both.items() if "sparql" in k or not k.endswith("_us")
        }
    print(
        f"\n{name}: {len(heads)} facts; typical entity {typical!r} ({degree[names.index(typical)]} out-facts), "
        f"hub {hub!r} ({degree.max()} out-facts)"
    )
    cols = ["load_s", "peak_mib", *(f"{w}_{q}_us" for w in ("typical", "hub") for q in ("rel", "top5", "2hop"))]
    rows = [[s, *[results[s].get(c, float("nan")) for c in cols]] for s in results]
    print(
        table(
            [
                "system",
                "load s",
                "peak MiB",
                "typ rel µs",
                "typ top5 µs",
                "typ 2hop µs",
                "hub rel µs",
                "hub top5 µs",
                "hub 2hop µs",
            ],
            rows,
        )
    )
    if "rdflib (triple API)" in results:
        k, r, q = results["kgnav"], results["rdflib (triple API)"], results["rdflib (SPARQL)"]
        print(
            f"kgnav vs rdflib: load {ratio(r, k, 'load_s')} faster, memory {ratio(k, r, 'peak_mib')} of rdflib's,"
            f" hub top-5 {ratio(r, k, 'hub_top5_us')} (triple API), {ratio(q, k, 'hub_top5_us')} (SPARQL)"
        )


def ratio(a: dict[str, float], b: dict[str, float], key: str) -> str:
    """``a[key] / b[key]`` as text, ``nan`` where either did not finish."""
    x, y = a.get(key, float("nan")), b.get(key, float("nan"))
    return f"{x / y:.1f}x" if np.isfinite(x) and np.isfinite(y) and y > 0 else "nan"


def whole_process(out: Path, n: int, timeout: float) -> None:
    """``kgnav kg load`` (default provenance, load + save) vs rdflib parsing the same triples, fresh processes."""
    names, h, r, t, w = synthetic(n, seed=2)
    paths = write_formats(out, names, h, r, t, w)
    kg_cmd = [
        sys.executable,
        "-m",
        "kgnav.cli",
        "kg",
        "load",
        str(paths["dump"]),
        "--out",
        str(out / "store"),
        "--quiet",
    ]
    rdf_cmd = [sys.executable, "-c", f"import rdflib; rdflib.Graph().parse({str(paths['nt'])!r}, format='nt')"]
    rows, times = [], {}
    for label, cmd in (
        ("kgnav kg load (ConceptNet dump, provenance kept)", kg_cmd),
        ("rdflib Graph.parse (N-Triples, + weight triples)", rdf_cmd),
    ):
        runs = []
        for _ in range(3 if label.startswith("kgnav") else 1):
            t0 = time.perf_counter()
            try:
                subprocess.run(cmd, capture_output=True, check=True, timeout=timeout)
                runs.append(time.perf_counter() - t0)
            except subprocess.TimeoutExpired:
                runs.append(float("nan"))
        times[label] = float(np.median(runs))
        rows.append([label, times[label]])
    kg, rdf = times[rows[0][0]], times[rows[1][0]]
    speedup = f"{rdf / kg:.1f}x" if np.isfinite(rdf) and np.isfinite(kg) else "nan"
    print(
        f"\nWhole process, {n} ConceptNet rows ({paths['dump'].stat().st_size / 2**20:.1f} MiB dump): "
        f"kgnav {speedup} rdflib's parse (target >= 10x)"
    )
    print(table(["process", "wall s (kgnav: median of 3)"], rows))


def conceptnet_scale(out: Path, n: int) -> None:
    names, h, r, t, w = synthetic(n, seed=1)
    paths = write_formats(out, names, h, r, t, w)
    rows = []
    for prov in (False, True):
        code = (
            "import json, re, sys, time\nt = time.perf_counter()\nfrom kgnav.knowledge import load\n"
            f"kg = load({str(paths['dump'])!r}, provenance={prov})\nload_s = time.perf_counter() - t\n"
            "from kgnav.knowledge.persist import save, open_store\n"
            f"save(kg, {str(out / 'store')!r})\n"
            "hwm = int(re.search(r'VmHWM:\\s+(\\d+)', open('/proc/self/status').read()).group(1)) / 1024\n"
            "print(json.dumps({'edges': kg.num_edges, 'load_s': load_s, 'peak_mib': hwm}))\n"
        )
        res = json.loads(
            subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
        )
        reopen = (
            "import json, re, time\nt = time.perf_counter()\nfrom kgnav.knowledge.persist import open_store\n"
            f"kg = open_store({str(out / 'store')!r}); kg.facts(kg.entities[0])\n"
            "print(time.perf_counter() - t)\n"
        )
        res["reopen_s"] = float(
            subprocess.run([sys.executable, "-c", reopen], capture_output=True, text=True, check=True).stdout
        )
        rows.append([f"kgnav load, provenance={prov}", res["edges"], res["load_s"], res["peak_mib"], res["reopen_s"]])
    for extra in ([], ["--no-provenance"]):
        cli = [
            sys.executable,
            "-c",
            "import sys; from kgnav.cli import main; rc = main(sys.argv[1:]); "
            "assert 'torch' not in sys.modules; raise SystemExit(rc)",
            "kg",
            "load",
            str(paths["dump"]),
            "--out",
            str(out / "cli_store"),
            "--quiet",
            *extra,
        ]
        t0 = time.perf_counter()
        subprocess.run(cli, capture_output=True, check=True)
        label = "whole process: kgnav kg load " + " ".join(extra) + " (load + save, no torch)"
        rows.append([label, n, time.perf_counter() - t0, float("nan"), float("nan")])
    print(f"\nConceptNet scale: a {n}-row synthetic ConceptNet dump ({paths['dump'].stat().st_size / 2**20:.0f} MiB)")
    print(table(["run", "edges", "load s", "peak MiB", "reopen s (incl. first query)"], rows))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--triples", type=int, default=1_000_000)
    parser.add_argument("--conceptnet-edges", type=int, default=3_400_000)
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--skip-rdflib", action="store_true", help="rdflib takes minutes and GBs at 1M")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--worker-timeout", type=float, default=420, help="seconds per system; unfinished: nan")
    parser.add_argument("--whole-process-rows", type=int, default=200_000, help="rows of the whole-process race")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        (root / "hh").mkdir()
        hh = household(root / "hh")
        if hh is not None:
            from kgnav.knowledge import load

            kg = load(hh["dump"], provenance=False)
            compare("household", hh, np.asarray(kg.head), [re.sub(r"[^A-Za-z0-9]", "_", e) for e in kg.entities], args)
        else:
            print("real household files not found; set KGNAV_DATA (skipping that table)")
        global RELATIONS
        RELATIONS = ["RelatedTo", "IsA", "AtLocation", "UsedFor", "PartOf", "HasA", "CapableOf", "Synonym"]
        (root / "syn").mkdir()
        names, h, r, t, w = synthetic(args.triples, args.seed)
        paths = write_formats(root / "syn", names, h, r, t, w)
        compare("synthetic", paths, h, names, args)
        (root / "wp").mkdir()
        whole_process(root / "wp", args.whole_process_rows, args.worker_timeout)
        (root / "cn").mkdir()
        conceptnet_scale(root / "cn", args.conceptnet_edges)


if __name__ == "__main__":
    main()
