"""ConceptNet loading: real dumps, both readers agree, bad rows, fuzzing."""

from __future__ import annotations

import contextlib
import gzip
import io
import json
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kgnav.errors import DataFormatError, KgnavError
from kgnav.knowledge import GraphBuilder, load
from kgnav.knowledge.conceptnet_fast import read_conceptnet_file
from kgnav.knowledge.loaders import LoadReport, open_text, read_conceptnet

ROW = (
    "/a/[/r/AtLocation/,/c/en/cup/,/c/en/kitchen/]\t/r/AtLocation\t/c/en/cup\t/c/en/kitchen/n\t"
    '{"dataset": "/d/conceptnet/4/en", "license": "cc:by/4.0", "weight": 2.0}'
)


def both_readers(path: Path, **kwargs: object) -> tuple[tuple[object, ...], tuple[object, ...]]:
    """Load a file with the Arrow reader and with the row reader; return comparable summaries."""
    out = []
    for fast in (True, False):
        b = GraphBuilder()
        report: LoadReport | None
        if fast:
            report = read_conceptnet_file(path, b, **kwargs)  # type: ignore[arg-type]
            assert report is not None
        else:
            with open_text(path) as fh:
                report = read_conceptnet(fh, b, source=str(path), **kwargs)  # type: ignore[arg-type]
        kg = b.build()
        facts = sorted(
            (kg.entities[h], kg.relations[r], kg.entities[t], w)
            for h, r, t, w in zip(kg.head, kg.rel, kg.tail, kg.weight, strict=True)
        )
        attrs = sorted(
            zip(kg.entities, kg.attrs.get("lang", [""] * kg.num_entities), strict=True)
        )  # pos/sense: first seen
        out.append((report.rows, report.bad, report.filtered, kg.merged, facts, attrs))
    return out[0], out[1]


def test_real_testdata_counts(knowledge_data_dir: Path) -> None:
    path = knowledge_data_dir / "conceptnet5_testdata" / "assertions.csv"
    reports: list[LoadReport] = []
    kg = load(path, reports=reports)
    assert reports[0].rows == 96  # rows with both ends English (SOURCE.md)
    assert reports[0].rows + reports[0].filtered == 764
    assert reports[0].bad == 0
    assert ("wheat", "AtLocation", "field", 2.0) in kg.facts("wheat")
    everything = load(path, lang=None, reports=reports)
    assert reports[-1].rows == 764 - 82  # external URLs dropped unless asked for
    assert "テスト@ja" in everything


def test_duplicates_merge(knowledge_data_dir: Path) -> None:
    path = knowledge_data_dir / "conceptnet5_testdata" / "conceptnet4_flat_0.csv"
    reports: list[LoadReport] = []
    kg = load(path, lang=None, reports=reports)
    assert reports[0].rows == 12
    assert kg.num_edges == 7 and kg.merged == 5  # 12 per-source rows, 7 distinct edges
    assert kg.provenance is not None
    assert max(len(kg.provenance.of(e)["records"]) for e in range(kg.num_edges)) >= 2  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "name",
    [
        "conceptnet5_testdata/assertions.csv",
        "conceptnet5_testdata_edges/wordnet.csv",
        "conceptnet5_testdata_edges/dbpedia_en.csv",
        "conceptnet5_testdata_edges/wiktionary_en.csv",
        "aloof_conceptnet56_household/PartOf.csv",
        "aloof_conceptnet56_household/AtLocation.csv",
    ],
)
@pytest.mark.parametrize("lang", ["en", None])
def test_arrow_and_row_readers_agree(knowledge_data_dir: Path, name: str, lang: str | None) -> None:
    fast, slow = both_readers(knowledge_data_dir / name, lang=lang, keep_external=lang is None)
    assert fast == slow


def test_household_scale(knowledge_data_dir: Path) -> None:
    folder = knowledge_data_dir / "aloof_conceptnet56_household"
    reports: list[LoadReport] = []
    kg = load(sorted(folder.glob("*.csv")), reports=reports)
    assert [r.rows for r in reports] == [7697, 449, 1216, 6295]
    assert reports[2].filtered == 2  # two PartOf rows start at French nodes
    assert "bedroom" in {f.tail for f in kg.facts("pillow", relation="AtLocation")}
    assert "blanket" in {f.head for f in kg.facts("bedroom", relation="AtLocation", direction="in")}


def test_gzip_is_transparent(tmp_path: Path) -> None:
    plain = tmp_path / "a.csv"
    plain.write_text(ROW + "\n")
    packed = tmp_path / "a.csv.gz"
    with gzip.open(packed, "wt") as fh:
        fh.write(ROW + "\n")
    assert load(packed, format="conceptnet").facts("cup") == load(plain).facts("cup")


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("a\tb\tc", "expected 5 tab-separated columns, found 3"),
        (ROW.replace('"weight": 2.0', '"w": 2.0'), "no numeric 'weight'"),
        (ROW.rsplit("\t", 1)[0] + "\tnot json", "not an object"),
    ],
)
def test_strict_names_file_and_line(tmp_path: Path, line: str, message: str) -> None:
    path = tmp_path / "dump.csv"
    path.write_text(f"{ROW}\n{ROW}\n{line}\n")
    with pytest.raises(DataFormatError, match=rf"dump.csv:3: .*{message}"):
        load(path, format="conceptnet", errors="strict")
    reports: list[LoadReport] = []
    kg = load(path, format="conceptnet", reports=reports)
    assert reports[0].bad == 1 and reports[0].rows == 2 and kg.merged == 1
    assert reports[0].first_bad[0].startswith(f"{path}:3:")


rows = st.lists(
    st.one_of(
        st.just(ROW),
        st.text(max_size=80),
        st.builds(lambda r, cut: r[:cut], st.just(ROW), st.integers(0, len(ROW))),
        st.builds(lambda r, s: r.replace("2.0", s), st.just(ROW), st.text(max_size=6)),
        st.builds(lambda r, s: r.replace("\t", s, 1), st.just(ROW), st.sampled_from(["", " ", "\t\t"])),
    ),
    max_size=12,
)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows, st.sampled_from(["skip", "strict"]))
def test_fuzz_rows_never_crash(tmp_path: Path, lines: list[str], errors: str) -> None:
    text = "\n".join(lines) + "\n"
    path = tmp_path / "fuzz.csv"
    path.write_text(text, encoding="utf-8", errors="replace")
    for source in ("file", "stream", "arrow"):
        try:
            if source == "file":
                load(path, format="conceptnet", errors=errors)  # type: ignore[arg-type]
            elif source == "stream":
                read_conceptnet(io.StringIO(text), GraphBuilder(), errors=errors)  # type: ignore[arg-type]
            else:  # the Arrow reader reads the file as the row reader does, or declines (None); never raises
                report = read_conceptnet_file(path, GraphBuilder(), errors=errors)  # type: ignore[arg-type]
                if report is not None:
                    with open_text(path) as fh:
                        rows = read_conceptnet(fh, GraphBuilder(), errors="skip")
                    assert (report.rows, report.bad, report.filtered) == (rows.rows, rows.bad, rows.filtered)
        except KgnavError:
            assert errors == "strict" and source != "arrow"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=300))
def test_fuzz_random_bytes(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "bytes.ttl"
    path.write_bytes(data)
    stopped = None
    try:
        load(path, format="conceptnet")
    except KgnavError as err:  # in skip mode only a corrupt container may stop a load
        stopped = err
    assert stopped is None or data[:2] == b"\x1f\x8b"
    for fmt in ("jsonld", "vg", "triples", "csv", "rdf"):
        with contextlib.suppress(KgnavError):  # a typed error is fine; anything else fails the test
            load(path, format=fmt)  # type: ignore[arg-type]


def test_jsonld(knowledge_data_dir: Path, tmp_path: Path) -> None:
    folder = knowledge_data_dir / "aloof_conceptnet56_household" / "raw_api_sample"
    reports: list[LoadReport] = []
    kg = load(sorted(folder.glob("*.json")), reports=reports)
    raw = json.loads((folder / "bed_AtLocation_0.json").read_text())
    assert reports[1].rows + reports[1].filtered + reports[1].bad == len(raw["edges"])
    assert "bedroom" in {f.tail for f in kg.facts("pillow", relation="AtLocation")}
    copy = tmp_path / "bad.json"
    shutil.copy(folder / "bed_AtLocation_0.json", copy)
    copy.write_text(copy.read_text()[:-20])
    with pytest.raises(DataFormatError, match="bad.json:.*not valid JSON"):
        load(copy)


def test_line_numbers_across_chunks(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import kgnav.knowledge.conceptnet_fast as fast

    monkeypatch.setattr(fast, "CHUNK_BYTES", 700)  # several rows per chunk, many chunks
    lines = []
    for i in range(60):
        row = ROW.replace("cup", f"cup{i}")
        lines.append(row if i % 7 else row.replace('"weight": 2.0', '"w": 1'))
        if i % 11 == 5:
            lines.append("three\tcolumns\tonly")
        if i % 13 == 3:
            lines.append("")
    path = tmp_path / "chunks.csv"
    path.write_text("\n".join(lines) + "\n")
    b = GraphBuilder()
    arrow = fast.read_conceptnet_file(path, b)
    with open_text(path) as fh:
        rows = read_conceptnet(fh, GraphBuilder(), source=str(path))
    assert arrow is not None
    assert (arrow.rows, arrow.bad, arrow.filtered) == (rows.rows, rows.bad, rows.filtered)
    truly_bad = {n for n, line in enumerate(lines, start=1) if "three" in line or '"w"' in line}
    reported = {int(x.split(":")[1]) for x in arrow.first_bad}
    assert len(reported) == 5 and reported <= truly_bad


def test_provenance_same_from_both_readers(knowledge_data_dir: Path) -> None:
    path = knowledge_data_dir / "conceptnet5_testdata" / "conceptnet4_flat_0.csv"
    graphs = []
    for fast in (True, False):
        b = GraphBuilder()
        if fast:
            assert read_conceptnet_file(path, b, lang=None) is not None
        else:
            with open_text(path) as fh:
                read_conceptnet(fh, b, lang=None)
        graphs.append(b.build())
    by_fact = [
        {f: kg.provenance.of(e) for e, f in enumerate(kg.facts_of(range(kg.num_edges)))}  # type: ignore[union-attr]
        for kg in graphs
    ]
    assert by_fact[0] == by_fact[1]
    assert any(len(p["records"]) > 1 for p in by_fact[0].values())  # type: ignore[arg-type]


@pytest.mark.parametrize("space", ["\x85", "\x0b", "\u2003"])
def test_both_readers_refuse_a_weight_after_a_non_ascii_space(tmp_path: Path, space: str) -> None:
    """Hypothesis found it: Python's ``\\s`` took U+0085 before the weight where Arrow's RE2 does not."""
    row = f'/a/[/r/IsA/,/c/en/a/,/c/en/b/]\t/r/IsA\t/c/en/a\t/c/en/b\t{{"dataset": "/d/x", "weight":{space}1.0}}\n'
    path = tmp_path / "row.csv"
    path.write_text(row + row.replace(space, " "), encoding="utf-8")
    report = read_conceptnet_file(path, GraphBuilder(), errors="skip")
    with open_text(path) as fh:
        rows = read_conceptnet(fh, GraphBuilder(), errors="skip")
    assert (rows.rows, rows.bad) == (1, 1)
    assert report is None or (report.rows, report.bad) == (1, 1)
