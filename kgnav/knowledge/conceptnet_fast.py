"""The vectorised ConceptNet dump reader: Arrow's CSV parser and compute kernels, no per-row Python.

Same rules and results as :func:`kgnav.knowledge.loaders.read_conceptnet` (tested against it on the
real dumps), several times faster: rows are split by Arrow's C++ CSV reader, weights and datasets are
read with RE2 kernels, and labels are derived once per distinct node URI. The file is parsed in
8 MiB chunks and the JSON column is dropped chunk by chunk (only node URIs are kept, for one interning
pass), so memory stays far below the file's size. Per-edge provenance stays in Arrow string buffers,
never as millions of Python strings.

It declines (returns ``None``) where the row-by-row reader must speak instead: text that is not
UTF-8, and ``errors="strict"`` when some row is bad (the row-by-row reader then names its line).
"""

from __future__ import annotations

import codecs
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pcsv
from numpy.typing import NDArray

from kgnav.knowledge.loaders import Errors, LoadReport
from kgnav.knowledge.store import GraphBuilder

__all__ = ["read_conceptnet_file"]

_NUM = r"-?[0-9]+(?:\.[0-9]*)?(?:[eE][-+]?[0-9]+)?"
_WEIGHT_ANY = r'"weight":\s*(?P<w>' + _NUM + r")"
_DATASET_HEAD = r'^\{"dataset": "(?P<d>[^"]*)"'
_DATASET_ANY = r'"dataset": "(?P<d>[^"]*)"'
_NODE = r"^/c/(?P<lang>[^/]+)/(?P<term>[^/]+)(?:/(?P<pos>[^/]*)(?:/(?P<sense>.*))?)?$"


def read_conceptnet_file(
    path: str | Path,
    builder: GraphBuilder,
    *,
    lang: str | None = "en",
    keep_external: bool = False,
    errors: Errors = "skip",
    progress: bool = False,
) -> LoadReport | None:
    """Read a ConceptNet assertion dump into ``builder``; ``None`` when the row reader must do it."""
    source = str(path)
    report = LoadReport(source)
    invalid: list[int] = []
    blank: list[int] = []

    def on_invalid(row: pcsv.InvalidRow) -> str:
        line = batches.line_offset + int(row.number or 0)
        (blank if not row.text.strip() else invalid).append(line)
        if row.text.strip() and len(report.first_bad) < 5:
            report.first_bad.append(f"{source}:{line}: expected 5 tab-separated columns, found {row.actual_columns}")
        return "skip"

    batches = _Batches(path, on_invalid, progress)

    if not _is_utf8(path):
        return None  # the row reader decodes with replacement characters and counts what breaks
    relations: dict[str, int] = {}
    ordinal = 0  # parsed rows so far (their file lines differ by the rows Arrow skipped)
    kept: list[tuple[NDArray[np.int64], pa.Array, pa.Array]] = []  # per chunk: rows kept, their ends
    columns: list[list[NDArray[np.generic]]] = [[], [], [], []]  # rel ids, weights, datasets, (info)
    infos: list[pa.Array] = []
    try:
        for rel_col, start_col, end_col, info in batches:
            weight_ok, weights = _weights(info)
            empty = pc.and_(pc.equal(pc.utf8_length(info), 0), pc.equal(pc.utf8_length(rel_col), 0))
            bad = ~weight_ok & ~empty.to_numpy(zero_copy_only=False)  # a blank line is no bad row
            report.bad += int(bad.sum())
            if errors == "strict" and (report.bad or invalid):
                return None  # the row reader names the first bad line
            if bad.any() and len(report.first_bad) < 5:
                lines = _line_numbers(
                    ordinal + np.flatnonzero(bad)[: 5 - len(report.first_bad)], sorted(invalid + blank)
                )
                report.first_bad.extend(
                    f"{source}:{n}: JSON column is not an object with a numeric 'weight'" for n in lines
                )
            rows = np.flatnonzero(weight_ok)
            take = pa.array(rows)
            kept.append((rows, start_col.take(take), end_col.take(take)))
            columns[0].append(_intern_relations(builder, relations, rel_col)[rows])
            columns[1].append(weights[rows])
            if builder.provenance:
                columns[2].append(_datasets(builder, info)[rows])
                infos.append(info.take(take))
            ordinal += len(info)
    except (pa.ArrowException, UnicodeDecodeError):
        return None  # something Arrow cannot split: the row reader reports it
    report.bad += len(invalid)
    if errors == "strict" and invalid:
        return None
    # the node URIs of the whole file, interned in one pass (the JSON column is gone by now)
    n = sum(len(k[1]) for k in kept)
    ends = pa.chunked_array([k[1] for k in kept] + [k[2] for k in kept], type=pa.string())
    ids = _node_ids(builder, ends.combine_chunks(), lang, keep_external) if n else np.zeros(0, np.int64)
    heads, tails = ids[:n], ids[n:]
    keep = (heads >= 0) & (tails >= 0)
    report.filtered = int((~keep).sum())
    report.rows = int(keep.sum())
    sel = np.flatnonzero(keep)
    builder.extend(
        heads[sel],
        np.concatenate(columns[0])[sel] if n else heads,
        tails[sel],
        np.concatenate(columns[1])[sel] if n else np.zeros(0),
        np.concatenate(columns[2])[sel] if builder.provenance and n else None,
        pa.chunked_array(infos, type=pa.string()).take(pa.array(sel)) if builder.provenance and n else None,
    )
    return report


def _is_utf8(path: str | Path) -> bool:
    decoder = codecs.getincrementaldecoder("utf-8")()
    with open(path, "rb") as fh:
        try:
            while chunk := fh.read(1 << 24):
                decoder.decode(chunk)
            decoder.decode(b"", final=True)
        except UnicodeDecodeError:
            return False
    return True


CHUNK_BYTES = 8 << 20
"""Bytes parsed per Arrow call: memory stays bounded by a few chunks, whatever the file's size."""


class _Batches:
    """(relation, start, end, info) columns of a dump, one chunk of whole lines at a time.

    The file is cut at line ends into :data:`CHUNK_BYTES` pieces, each parsed by one ``read_csv`` call
    (Arrow's own streaming reader reads far ahead, holding most of a large file in memory).
    :attr:`line_offset` is the number of lines before the chunk being parsed, so that the invalid-row
    handler can turn chunk-relative row numbers into file lines.
    """

    def __init__(self, path: str | Path, on_invalid: object, progress: bool) -> None:
        self.path, self.progress, self.line_offset = Path(path), progress, 0
        self.read = pcsv.ReadOptions(
            column_names=[f"f{i}" for i in range(5)], use_threads=False, block_size=2 * CHUNK_BYTES
        )
        self.parse = pcsv.ParseOptions(
            delimiter="\t",
            quote_char=False,
            escape_char=False,
            newlines_in_values=False,
            invalid_row_handler=on_invalid,
            ignore_empty_lines=False,
        )
        self.convert = pcsv.ConvertOptions(
            column_types={f"f{i}": pa.string() for i in range(5)}, include_columns=["f1", "f2", "f3", "f4"]
        )

    def _chunks(self) -> Iterator[bytes]:
        rest = b""
        with self.path.open("rb") as fh:
            while data := fh.read(CHUNK_BYTES):
                buf = rest + data
                cut = buf.rfind(b"\n") + 1
                chunk, rest = buf[:cut], buf[cut:]
                if chunk:
                    yield chunk
        if rest:
            yield rest + b"\n"

    def __iter__(self) -> Iterator[list[pa.Array]]:
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(desc=f"loading {self.path.name}", total=self.path.stat().st_size, unit="B", unit_scale=True)
        for chunk in self._chunks():
            table = pcsv.read_csv(pa.py_buffer(chunk), read_options=self.read, parse_options=self.parse,
                                  convert_options=self.convert)  # fmt: skip
            yield [table.column(i).combine_chunks() for i in range(4)]
            self.line_offset += chunk.count(b"\n")
            if bar is not None:
                bar.update(len(chunk))
        if bar is not None:
            bar.close()


def _weights(info: pa.Array) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Weight per row, for rows whose JSON column is an object with a numeric ``weight``."""
    is_object = pc.and_(pc.starts_with(info, "{"), pc.ends_with(info, "}"))
    values = pc.struct_field(pc.extract_regex(info, _WEIGHT_ANY), [0])
    values = pc.if_else(is_object, values, pa.scalar(None, pa.string()))
    ok = pc.is_valid(values).to_numpy(zero_copy_only=False)
    weights = pc.cast(pc.fill_null(values, "0"), pa.float64()).to_numpy(zero_copy_only=False)
    return ok, weights


def _with_fallback(info: pa.Array, found: pa.Array, pattern: str) -> pa.Array:
    """``found``, with its nulls filled by ``pattern`` searched over those rows only."""
    missing = np.flatnonzero(pc.is_null(found).to_numpy(zero_copy_only=False))
    if missing.size == 0:
        return found
    again = pc.struct_field(pc.extract_regex(info.take(pa.array(missing)), pattern), [0])
    mask = np.zeros(len(found), dtype=bool)
    mask[missing] = True
    if isinstance(again, pa.ChunkedArray):
        again = again.combine_chunks()
    return pc.replace_with_mask(found, pa.array(mask), again)


def _datasets(builder: GraphBuilder, info: pa.Array) -> NDArray[np.int16]:
    found = _with_fallback(info, pc.struct_field(pc.extract_regex(info, _DATASET_HEAD), [0]), _DATASET_ANY)
    encoded = pc.dictionary_encode(found)
    codes = np.array([builder.dataset_code(d) for d in encoded.dictionary.to_pylist()] + [-1], dtype=np.int16)
    indices = pc.fill_null(encoded.indices, len(encoded.dictionary)).to_numpy(zero_copy_only=False)
    out: NDArray[np.int16] = codes[indices]
    return out


def _node_ids(builder: GraphBuilder, uris: pa.Array, lang: str | None, external: bool) -> NDArray[np.int64]:
    """Entity id of every URI (-1 when filtered), each distinct URI labelled and interned once."""
    encoded = pc.dictionary_encode(uris)
    ids = _entity_ids(builder, encoded.dictionary, lang, external)
    out: NDArray[np.int64] = ids[encoded.indices.to_numpy(zero_copy_only=False)]
    return out


def _entity_ids(builder: GraphBuilder, uris: pa.Array, lang: str | None, external: bool) -> NDArray[np.int64]:
    """Entity id per distinct URI (-1 when filtered), labels derived as ``labels.parse_node`` does."""
    parts = pc.extract_regex(uris, _NODE)
    node_lang = pc.struct_field(parts, [0])
    term = pc.struct_field(parts, [1])
    label = pc.utf8_trim_whitespace(pc.utf8_lower(pc.replace_substring_regex(term, r"[_#\s]+", " ")))
    is_url = pc.match_substring(uris, "://")
    out = np.full(len(uris), -1, dtype=np.int64)
    keep = pc.is_valid(term)
    if lang is not None:
        keep = pc.and_(keep, pc.equal(node_lang, lang))
    rows = pa.array(np.flatnonzero(keep.to_numpy(zero_copy_only=False)))
    label, node_lang = pc.take(label, rows), pc.take(node_lang, rows)
    if len(builder.aliases):
        label = pa.array([builder.aliases.canonical(x) for x in label.to_pylist()], type=pa.string())
    # the entity key: the label, with "@lang" unless English (see store._key)
    suffixed = pc.binary_join_element_wise(label, node_lang, "@")
    keys = pc.if_else(pc.equal(node_lang, "en"), label, suffixed)
    out[rows.to_numpy()] = builder.intern_keys(
        keys.to_pylist(),
        node_lang,
        pc.take(pc.struct_field(parts, [2]), rows),
        pc.take(pc.struct_field(parts, [3]), rows),
    )
    if external:
        url_rows = np.flatnonzero(is_url.to_numpy(zero_copy_only=False))
        out[url_rows] = [builder.entity(u) for u in pc.take(uris, pa.array(url_rows)).to_pylist()]
    return out


def _intern_relations(builder: GraphBuilder, known: dict[str, int], rels: pa.Array) -> NDArray[np.int64]:
    from kgnav.knowledge.labels import relation_name

    encoded = pc.dictionary_encode(rels)
    names = encoded.dictionary.to_pylist()
    for r in names:
        if r not in known:
            known[r] = builder.relation(relation_name(r))
    ids = np.array([known[r] for r in names], dtype=np.int64)
    out: NDArray[np.int64] = ids[encoded.indices.to_numpy(zero_copy_only=False)]
    return out


def _line_numbers(ordinals: NDArray[np.int64], skipped: list[int]) -> list[int]:
    """1-based file lines of parsed rows (by ordinal), given the sorted lines Arrow skipped."""
    skip = np.asarray(skipped, dtype=np.int64)
    shifted = skip - np.arange(skip.size)
    return [int(o + 1 + np.searchsorted(shifted, o + 1, side="right")) for o in ordinals]
