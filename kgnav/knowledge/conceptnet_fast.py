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
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pcsv
from numpy.typing import NDArray

from kgnav.knowledge.builder import GraphBuilder
from kgnav.knowledge.loaders import Errors, LoadReport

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
    """Read a ConceptNet assertion dump into ``builder``; ``None`` when the row reader must do it.

    Chunks are parsed and their JSON columns read by two worker threads (Arrow's kernels release the
    GIL); everything that interns a name runs on the calling thread, in file order, so ids do not
    depend on timing.
    """
    if not _is_utf8(path):
        return None  # the row reader decodes with replacement characters and counts what breaks
    source = str(path)
    report = LoadReport(source)
    relations: dict[str, int] = {}
    ordinal = 0  # parsed rows so far (their file lines differ by the rows Arrow skipped)
    skipped: list[int] = []  # file lines Arrow did not parse (wrong column count)
    parts: list[_Chunk] = []
    try:
        for chunk in _parse_chunks(Path(path), progress, keep_info=builder.provenance):
            report.bad += int(chunk.bad.sum()) + len(chunk.invalid)
            if errors == "strict" and report.bad:
                return None  # the row reader names the first bad line
            skipped.extend(chunk.skipped)
            for line, columns in chunk.invalid_text[: 5 - len(report.first_bad)]:
                report.first_bad.append(f"{source}:{line}: expected 5 tab-separated columns, found {columns}")
            if chunk.bad.any() and len(report.first_bad) < 5:
                lines = _line_numbers(ordinal + np.flatnonzero(chunk.bad)[: 5 - len(report.first_bad)], skipped)
                report.first_bad.extend(
                    f"{source}:{n}: JSON column is not an object with a numeric 'weight'" for n in lines
                )
            chunk.rel_ids = _map_names(chunk.rel_names, chunk.rel_codes, lambda r: _relation_id(builder, relations, r))
            if builder.provenance:
                chunk.dataset_ids = _map_names(chunk.dataset_names, chunk.dataset_codes, builder.dataset_code)
            ordinal += chunk.n_rows
            parts.append(chunk)
    except (pa.ArrowException, UnicodeDecodeError):
        return None  # something Arrow cannot split: the row reader reports it
    _extend(builder, parts, lang, keep_external, report)
    del parts
    pa.default_memory_pool().release_unused()  # hand Arrow's freed pages back before the build sorts
    return report


def _relation_id(builder: GraphBuilder, known: dict[str, int], uri: str) -> int:
    from kgnav.knowledge.labels import relation_name

    rid = known.get(uri)
    if rid is None:
        rid = known[uri] = builder.relation(relation_name(uri))
    return rid


def _map_names(names: list[str | None], codes: NDArray[np.int64], to_id: Callable[[str], int]) -> NDArray[np.int64]:
    table = np.array([to_id(n) if n is not None else -1 for n in names] + [-1], dtype=np.int64)
    out: NDArray[np.int64] = table[codes]
    return out


def _extend(builder: GraphBuilder, parts: list[_Chunk], lang: str | None, external: bool, report: LoadReport) -> None:
    """Intern the node URIs of the whole file in one pass and hand the edges to the builder."""
    n = sum(len(p.starts) for p in parts)
    if n == 0:
        return
    ends = pa.chunked_array([p.starts for p in parts] + [p.ends for p in parts], type=pa.string())
    ids = _node_ids(builder, ends, lang, external)
    heads, tails = ids[:n], ids[n:]
    keep = (heads >= 0) & (tails >= 0)
    report.filtered = int((~keep).sum())
    report.rows = int(keep.sum())
    sel = np.flatnonzero(keep)
    builder.extend(
        heads[sel],
        np.concatenate([p.rel_ids for p in parts])[sel],
        tails[sel],
        np.concatenate([p.weights for p in parts])[sel],
        np.concatenate([p.dataset_ids for p in parts]) if builder.provenance else None,
        pa.chunked_array([p.info for p in parts], type=pa.string()) if builder.provenance else None,
        _info_rows(parts)[sel] if builder.provenance else None,
    )


def _info_rows(parts: list[_Chunk]) -> NDArray[np.int64]:
    """For every row with a weight, its row among all parsed rows of the file."""
    offsets = np.cumsum([0] + [p.n_rows for p in parts[:-1]])
    return np.concatenate([p.info_rows + off for p, off in zip(parts, offsets, strict=True)])


@dataclass
class _Chunk:
    """What a worker extracts from one chunk of lines (rows with a weight only, but ``bad`` covers all)."""

    n_rows: int
    bad: NDArray[np.bool_]
    invalid: list[int]
    skipped: list[int]
    invalid_text: list[tuple[int, int]]
    starts: pa.Array
    ends: pa.Array
    weights: NDArray[np.float64]
    rel_names: list[str | None]
    rel_codes: NDArray[np.int64]
    dataset_names: list[str | None] = field(default_factory=list)
    dataset_codes: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    info: pa.Array | None = None
    info_rows: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    rel_ids: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    dataset_ids: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))


def _encode(column: pa.Array) -> tuple[list[str | None], NDArray[np.int64]]:
    """Distinct values and, per row, the index of its value (nulls: the last index)."""
    encoded = pc.dictionary_encode(column)
    names = encoded.dictionary.to_pylist()
    return names, pc.fill_null(encoded.indices, len(names)).to_numpy(zero_copy_only=False).astype(np.int64)


def _work(data: bytes, line_offset: int, keep_info: bool) -> _Chunk:
    invalid: list[int] = []
    skipped: list[int] = []
    texts: list[tuple[int, int]] = []

    def on_invalid(row: pcsv.InvalidRow) -> str:
        line = line_offset + int(row.number or 0)
        skipped.append(line)
        if row.text.strip():  # a blank line is no bad row
            invalid.append(line)
            texts.append((line, row.actual_columns))
        return "skip"

    table = pcsv.read_csv(
        pa.py_buffer(data), read_options=_READ, parse_options=_parse_options(on_invalid), convert_options=_CONVERT
    )
    rel_col, start_col, end_col, info = (_single(table.column(i)) for i in range(4))
    weight_ok, weights = _weights(info)
    empty = pc.and_(pc.equal(pc.utf8_length(info), 0), pc.equal(pc.utf8_length(rel_col), 0))
    bad = ~weight_ok & ~empty.to_numpy(zero_copy_only=False)  # a blank line is no bad row
    rows = np.flatnonzero(weight_ok)
    take = pa.array(rows)
    rel_names, rel_codes = _encode(rel_col)
    chunk = _Chunk(
        len(info),
        bad,
        invalid,
        skipped,
        texts,
        start_col.take(take),
        end_col.take(take),
        weights[rows],
        rel_names,
        rel_codes[rows],
    )
    if keep_info:  # records of every row stay as parsed; edges will point at their rows
        chunk.dataset_names, chunk.dataset_codes = _encode(_dataset_names(info))
        chunk.info, chunk.info_rows = info, rows
    return chunk


def _single(column: pa.ChunkedArray) -> pa.Array:
    """The column as one array (a chunk smaller than the block size parses into one: no copy)."""
    return column.chunk(0) if column.num_chunks == 1 else column.combine_chunks()


def _parse_chunks(path: Path, progress: bool, keep_info: bool) -> Iterator[_Chunk]:
    """Chunks of whole lines, parsed two at a time, yielded in file order (at most 3 in flight)."""
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(desc=f"loading {path.name}", total=path.stat().st_size, unit="B", unit_scale=True)
    with ThreadPoolExecutor(max_workers=2) as pool:
        pending: deque[tuple[Future[_Chunk], int]] = deque()
        line_offset = 0
        for data in _line_chunks(path):
            pending.append((pool.submit(_work, data, line_offset, keep_info), len(data)))
            line_offset += data.count(b"\n")
            if len(pending) >= 3:
                future, size = pending.popleft()
                yield future.result()
                if bar is not None:
                    bar.update(size)
        while pending:
            future, size = pending.popleft()
            yield future.result()
            if bar is not None:
                bar.update(size)
    if bar is not None:
        bar.close()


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


_READ = pcsv.ReadOptions(column_names=[f"f{i}" for i in range(5)], use_threads=False, block_size=2 * CHUNK_BYTES)
_CONVERT = pcsv.ConvertOptions(
    column_types={f"f{i}": pa.string() for i in range(5)}, include_columns=["f1", "f2", "f3", "f4"]
)


def _parse_options(on_invalid: Callable[[pcsv.InvalidRow], str]) -> pcsv.ParseOptions:
    return pcsv.ParseOptions(
        delimiter="\t",
        quote_char=False,
        escape_char=False,
        newlines_in_values=False,
        invalid_row_handler=on_invalid,
        ignore_empty_lines=False,
    )


def _line_chunks(path: Path) -> Iterator[bytes]:
    """The file in pieces of about :data:`CHUNK_BYTES`, each cut at a line end.

    Each piece is parsed by one ``read_csv`` call: Arrow's own streaming reader reads far ahead and
    would hold most of a large file in memory.
    """
    rest = b""
    with path.open("rb") as fh:
        while data := fh.read(CHUNK_BYTES):
            buf = rest + data
            cut = buf.rfind(b"\n") + 1
            chunk, rest = buf[:cut], buf[cut:]
            if chunk:
                yield chunk
    if rest:
        yield rest + b"\n"


def _weights(info: pa.Array) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Weight per row, for rows whose JSON column is an object with a numeric ``weight``."""
    is_object = pc.and_(pc.starts_with(info, "{"), pc.ends_with(info, "}"))
    # ConceptNet writes "weight" as the last key: search the last 40 bytes, then the whole text
    tail = pc.binary_slice(info.view(pa.binary()), -40).view(pa.string())
    values = _with_fallback(info, pc.struct_field(pc.extract_regex(tail, _WEIGHT_ANY), [0]), _WEIGHT_ANY)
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


def _dataset_names(info: pa.Array) -> pa.Array:
    """The ``dataset`` of each row's JSON (usually its first key), null when absent."""
    return _with_fallback(info, pc.struct_field(pc.extract_regex(info, _DATASET_HEAD), [0]), _DATASET_ANY)


def _node_ids(builder: GraphBuilder, uris: pa.ChunkedArray, lang: str | None, external: bool) -> NDArray[np.int64]:
    """Entity id of every URI (-1 when filtered), each distinct URI labelled and interned once."""
    encoded = pc.dictionary_encode(uris)  # one dictionary shared by all chunks, no concatenated copy
    if encoded.num_chunks == 0:
        return np.zeros(0, dtype=np.int64)
    ids = _entity_ids(builder, encoded.chunk(0).dictionary, lang, external)
    indices = np.concatenate([c.indices.to_numpy(zero_copy_only=False) for c in encoded.chunks])
    out: NDArray[np.int64] = ids[indices]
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


def _line_numbers(ordinals: NDArray[np.int64], skipped: list[int]) -> list[int]:
    """1-based file lines of parsed rows (by ordinal), given the sorted lines Arrow skipped."""
    skip = np.asarray(skipped, dtype=np.int64)
    shifted = skip - np.arange(skip.size)
    return [int(o + 1 + np.searchsorted(shifted, o + 1, side="right")) for o in ordinals]
