"""The vectorised ConceptNet dump reader: Arrow's CSV parser and compute kernels, no per-row Python.

Same rules and results as :func:`kgnav.knowledge.loaders.read_conceptnet` (tested against it on the
real dumps), several times faster: rows are split by Arrow's C++ CSV reader, weights and datasets are
read with RE2 kernels, and labels are derived once per distinct node URI. Per-edge provenance stays in
Arrow string buffers, never as millions of Python strings.

It declines (returns ``None``) where the row-by-row reader must speak instead: text that is not
UTF-8, and ``errors="strict"`` when some row is bad (the row-by-row reader then names its line).
"""

from __future__ import annotations

import codecs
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
        (blank if not row.text.strip() else invalid).append(int(row.number or 0))
        if row.text.strip() and len(report.first_bad) < 5:
            report.first_bad.append(
                f"{source}:{row.number}: expected 5 tab-separated columns, found {row.actual_columns}"
            )
        return "skip"

    if not _is_utf8(path):
        return None  # the row reader decodes with replacement characters and counts what breaks
    try:
        table = _read(path, on_invalid, progress)
    except (pa.ArrowException, UnicodeDecodeError):
        return None  # not UTF-8, or something Arrow cannot split: the row reader reports it
    info = table.column("f4")
    weight_ok, weights = _weights(info)
    bad = ~weight_ok
    n_bad = len(invalid) + int(bad.sum())
    if errors == "strict" and n_bad:
        return None
    if bad.any() and len(report.first_bad) < 5:
        lines = _line_numbers(np.flatnonzero(bad)[: 5 - len(report.first_bad)], sorted(invalid + blank))
        report.first_bad.extend(f"{source}:{n}: JSON column is not an object with a numeric 'weight'" for n in lines)
    report.bad = n_bad
    starts, ends = table.column("f2"), table.column("f3")
    heads, tails = _intern_nodes(builder, starts, ends, lang, keep_external)
    keep = weight_ok & (heads >= 0) & (tails >= 0)
    report.filtered = int((weight_ok & ~keep).sum())
    rels = _intern_relations(builder, table.column("f1"))
    rows = np.flatnonzero(keep)
    datasets = _datasets(builder, info) if builder.provenance else None
    builder.extend(
        heads[rows],
        rels[rows],
        tails[rows],
        weights[rows],
        datasets[rows] if datasets is not None else None,
        info.take(pa.array(rows)) if builder.provenance else None,
    )
    report.rows = int(rows.size)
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


def _read(path: str | Path, on_invalid: object, progress: bool) -> pa.Table:
    read = pcsv.ReadOptions(column_names=[f"f{i}" for i in range(5)], use_threads=False, block_size=1 << 24)
    parse = pcsv.ParseOptions(
        delimiter="\t",
        quote_char=False,
        escape_char=False,
        newlines_in_values=False,
        invalid_row_handler=on_invalid,
        ignore_empty_lines=False,
    )
    convert = pcsv.ConvertOptions(
        column_types={f"f{i}": pa.string() for i in range(5)}, include_columns=["f1", "f2", "f3", "f4"]
    )
    reader = pcsv.open_csv(str(path), read_options=read, parse_options=parse, convert_options=convert)
    batches = []
    if progress:
        from tqdm import tqdm

        bar = tqdm(desc=f"loading {Path(path).name}", unit=" rows", mininterval=0.5)
        for batch in reader:
            batches.append(batch)
            bar.update(batch.num_rows)
        bar.close()
    else:
        batches = list(reader)
    return pa.Table.from_batches(batches, schema=reader.schema)


def _weights(info: pa.ChunkedArray) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Weight per row, for rows whose JSON column is an object with a numeric ``weight``."""
    is_object = pc.and_(pc.starts_with(info, "{"), pc.ends_with(info, "}"))
    values = pc.struct_field(pc.extract_regex(info, _WEIGHT_ANY), [0])
    values = pc.if_else(is_object, values, pa.scalar(None, pa.string()))
    ok = pc.is_valid(values).to_numpy(zero_copy_only=False)
    weights = pc.cast(pc.fill_null(values, "0"), pa.float64()).to_numpy(zero_copy_only=False)
    return ok, weights


def _with_fallback(info: pa.ChunkedArray, found: pa.ChunkedArray, pattern: str) -> pa.Array:
    """``found``, with its nulls filled by ``pattern`` searched over those rows only."""
    found = found.combine_chunks()
    missing = np.flatnonzero(pc.is_null(found).to_numpy(zero_copy_only=False))
    if missing.size == 0:
        return found
    again = pc.struct_field(pc.extract_regex(info.take(pa.array(missing)), pattern), [0])
    mask = np.zeros(len(found), dtype=bool)
    mask[missing] = True
    if isinstance(again, pa.ChunkedArray):
        again = again.combine_chunks()
    return pc.replace_with_mask(found, pa.array(mask), again)


def _datasets(builder: GraphBuilder, info: pa.ChunkedArray) -> NDArray[np.int16]:
    found = _with_fallback(info, pc.struct_field(pc.extract_regex(info, _DATASET_HEAD), [0]), _DATASET_ANY)
    encoded = pc.dictionary_encode(found)
    codes = np.array([builder.dataset_code(d) for d in encoded.dictionary.to_pylist()] + [-1], dtype=np.int16)
    indices = pc.fill_null(encoded.indices, len(encoded.dictionary)).to_numpy(zero_copy_only=False)
    out: NDArray[np.int16] = codes[indices]
    return out


def _intern_nodes(
    builder: GraphBuilder, starts: pa.ChunkedArray, ends: pa.ChunkedArray, lang: str | None, external: bool
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    both = pa.chunked_array(starts.chunks + ends.chunks, type=pa.string())
    uris = pc.unique(both)
    position = pc.index_in(both, value_set=uris).to_numpy(zero_copy_only=False)
    entity = _entity_ids(builder, uris, lang, external)
    ids = entity[position]
    n = len(starts)
    return ids[:n], ids[n:]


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


def _intern_relations(builder: GraphBuilder, rels: pa.ChunkedArray) -> NDArray[np.int64]:
    from kgnav.knowledge.labels import relation_name

    encoded = pc.dictionary_encode(rels).combine_chunks()
    ids = np.array([builder.relation(relation_name(r)) for r in encoded.dictionary.to_pylist()], dtype=np.int64)
    out: NDArray[np.int64] = ids[encoded.indices.to_numpy(zero_copy_only=False)]
    return out


def _line_numbers(ordinals: NDArray[np.int64], skipped: list[int]) -> list[int]:
    """1-based file lines of parsed rows (by ordinal), given the sorted lines Arrow skipped."""
    skip = np.asarray(skipped, dtype=np.int64)
    shifted = skip - np.arange(skip.size)
    return [int(o + 1 + np.searchsorted(shifted, o + 1, side="right")) for o in ordinals]
