"""MCAP integrity (issue: integrity): CRCs and metadata checksums checked on every read and by
export; a damaged file is refused with one line naming the damaged part; format 1 still
reads, with a warning."""

from __future__ import annotations

import io
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from integrity_data import tiny_result
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from armcal.calib.errors import ArmcalError
from armcal.cli import main
from armcal.sim.dataset import IntegrityWarning, dataset_bytes, read_dataset

DATA = Path(__file__).resolve().parent / "data"
V1 = DATA / "dataset_v1_rigid_s3.mcap"


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    p = tmp_path_factory.mktemp("mcap") / "tiny.mcap"
    p.write_bytes(dataset_bytes(tiny_result(), foxglove=False))
    return p


def rewrite(data: bytes, edit_meta=None, data_crcs: bool = True, edit_message=None,
            **writer) -> bytes:
    """The same records in a freshly written file (valid CRCs), metadata passed through
    ``edit_meta(name, dict) -> dict`` and message payloads through ``edit_message(i, bytes)
    -> bytes``: a damaged file whose CRCs were recomputed. ``writer``: more options of the
    official mcap Writer (chunking, compression, CRCs)."""
    out = io.BytesIO()
    writer = {"compression": CompressionType.ZSTD, "enable_data_crcs": data_crcs, **writer}
    w = Writer(out, **writer)
    n = 0
    w.start(profile="armcal", library="test")
    schemas, channels = {}, {}
    for r in StreamReader(io.BytesIO(data)).records:
        if isinstance(r, Schema) and r.id not in schemas:
            schemas[r.id] = w.register_schema(r.name, r.encoding, r.data)
        elif isinstance(r, Channel) and r.id not in channels:
            channels[r.id] = w.register_channel(r.topic, r.message_encoding,
                                                schemas.get(r.schema_id, 0), r.metadata)
        elif isinstance(r, Message):
            payload = edit_message(n, r.data) if edit_message else r.data
            w.add_message(channels[r.channel_id], r.log_time, payload, r.publish_time,
                          r.sequence)
            n += 1
        elif isinstance(r, Metadata):
            meta = dict(r.metadata)
            w.add_metadata(r.name, edit_meta(r.name, meta) if edit_meta else meta)
    w.finish()
    return out.getvalue()


def _read_error(tmp_path, data: bytes) -> str:
    p = tmp_path / "bad.mcap"
    p.write_bytes(data)
    with pytest.raises(ArmcalError) as e:
        read_dataset(p)
    assert str(p) in str(e.value) and "\n" not in str(e.value)
    return str(e.value)


def test_rewrite_of_a_clean_file_reads_identically(clean, tmp_path):
    p = tmp_path / "same.mcap"
    p.write_bytes(rewrite(clean.read_bytes()))
    a, b = read_dataset(clean), read_dataset(p)
    assert np.array_equal(a.measured, b.measured) and a.truth == b.truth


def test_flipped_radius_in_artifacts_input_is_refused(clean, tmp_path):
    """The issue's case: one bit (14.7 -> 15.7 mm) in the stored artifacts_input."""
    data = clean.read_bytes()
    key = b'"artifacts_input": {"spheres": {"S1": {"radius_mm": 14.7'
    i = data.index(key) + len(key) - 3
    assert data[i:i + 1] == b"4"
    flipped = data[:i] + b"5" + data[i + 1:]
    assert "CRC mismatch in the data section" in _read_error(tmp_path, flipped)
    # the same damage with every CRC recomputed: the metadata checksum still sees it
    resealed = rewrite(data, lambda name, m: {
        **m, "json": m["json"].replace('"S1": {"radius_mm": 14.7', '"S1": {"radius_mm": 15.7')}
        if name == "armcal.truth" else m)
    msg = _read_error(tmp_path, resealed)
    assert "checksum mismatch in metadata armcal.truth: artifacts_input" in msg


def _chunk_span(data: bytes) -> tuple[int, int]:
    from mcap.reader import make_reader

    ix = make_reader(io.BytesIO(data)).get_summary().chunk_indexes[0]
    return ix.chunk_start_offset, ix.chunk_start_offset + ix.chunk_length


def test_flipped_bit_inside_a_chunk_is_refused(clean, tmp_path):
    """The issue's case: one bit of the touch data (compressed inside a chunk)."""
    data = clean.read_bytes()
    start, end = _chunk_span(data)
    for pos in range(end - 400, end - 100, 30):  # inside the compressed records
        b = bytearray(data)
        b[pos] ^= 0x04
        msg = _read_error(tmp_path, bytes(b))
        assert "CRC mismatch in a chunk of messages" in msg or "not a readable MCAP" in msg


def test_changed_truth_is_refused_by_calibrate_and_export(clean, tmp_path, capsys):
    def edit(name, m):
        if name != "armcal.truth":
            return m
        t = json.loads(m["json"])
        t["parameters"][1]["dx_mm"] += 1e-3
        return {"json": json.dumps(t)}

    p = tmp_path / "truth.mcap"
    p.write_bytes(rewrite(clean.read_bytes(), edit))
    for argv in (["export", p, "--truth", tmp_path / "t.json"],
                 ["calibrate", p, "--model", "rpy", "--out", tmp_path / "c.json"]):
        code = main([str(a) for a in argv])
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1
        assert "checksum mismatch in metadata armcal.truth (the ground truth)" in err
    assert not (tmp_path / "t.json").exists() and not (tmp_path / "c.json").exists()


def test_changed_seed_and_missing_checksums_are_refused(clean, tmp_path):
    seed = rewrite(clean.read_bytes(), lambda n, m: {**m, "seed": "4"} if n == "armcal" else m)
    assert "checksum mismatch in metadata armcal (scenario" in _read_error(tmp_path, seed)
    gone = rewrite(clean.read_bytes(),
                   lambda n, m: {"x": "y"} if n == "armcal.integrity" else m)
    assert "checksum mismatch" in _read_error(tmp_path, gone)


@pytest.mark.parametrize("writer", [
    {"data_crcs": False},  # the official writer's defaults
    {"data_crcs": False, "use_chunking": False},
    {"data_crcs": False, "enable_crcs": False, "compression": CompressionType.NONE},
    {"compression": CompressionType.LZ4, "chunk_size": 256},
], ids=["defaults", "unchunked", "no-crcs", "lz4-small-chunks"])
def test_a_file_rewritten_by_the_mcap_writer_reads_when_its_content_checks_out(
        clean, tmp_path, writer):
    """Another MCAP writer (other chunking, compression, CRCs left out: 0 = "not computed")
    with the same records: the touches carry their own checksum, so it reads the same."""
    p = tmp_path / "re.mcap"
    p.write_bytes(rewrite(clean.read_bytes(), **writer))
    a, b = read_dataset(clean), read_dataset(p)
    assert np.array_equal(a.measured, b.measured) and a.truth == b.truth


def test_an_edited_touch_is_refused_without_crcs(clean, tmp_path):
    def edit(i, payload):  # the third touch's first reading, one digit changed
        if i != 2:
            return payload
        m = json.loads(payload)
        m["measured"]["d0_mm"] += 0.001
        return json.dumps(m).encode()

    bad = rewrite(clean.read_bytes(), data_crcs=False, edit_message=edit)
    assert "checksum mismatch in the /probe messages" in _read_error(tmp_path, bad)


def test_zero_crc_is_refused_when_the_touches_carry_no_checksum(clean, tmp_path):
    """A format-2 file written before probe_sha256: its CRCs are what covers the touches."""
    def old(name, m):
        return {k: v for k, v in m.items() if k != "probe_sha256"} \
            if name == "armcal.integrity" else m

    assert read_dataset_ok(tmp_path, rewrite(clean.read_bytes(), old))
    zero = rewrite(clean.read_bytes(), old, data_crcs=False)
    assert "zero (missing) CRC of the data section" in _read_error(tmp_path, zero)


def read_dataset_ok(tmp_path, data: bytes) -> bool:
    p = tmp_path / "ok.mcap"
    p.write_bytes(data)
    return len(read_dataset(p)) > 0


def test_newer_format_is_refused(clean, tmp_path):
    def v3(name, m):
        return {**m, "format_version": "3"} if name == "armcal" else m

    assert "format_version '3'" in _read_error(tmp_path, rewrite(clean.read_bytes(), v3))


def test_format_1_reads_with_a_warning(tmp_path, capsys):
    with pytest.warns(IntegrityWarning, match="format 1 carries no checksums"):
        ds = read_dataset(V1)
    assert len(ds) == 120 and ds.seed == 3
    code = main(["export", str(V1), "--csv", str(tmp_path / "p.csv")])
    err = capsys.readouterr().err
    assert code == 0
    lines = err.strip().splitlines()  # the warning on one line, then export's summary
    assert len(lines) == 2 and lines[0].startswith("armcal: warning: ")
    assert lines[1].startswith(f"armcal export: {V1}: 120 touches -> probes ")


def test_format_1_and_2_of_the_same_run_read_the_same(tmp_path):
    from armcal.scenarios.schema import load_scenario
    from armcal.sim import simulate_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrityWarning)
        old = read_dataset(V1)
    p = tmp_path / "v2.mcap"
    p.write_bytes(dataset_bytes(simulate_scenario(load_scenario("rigid"), 3, workers=1),
                                foxglove=False))
    new = read_dataset(p)
    assert np.array_equal(old.measured, new.measured)
    assert list(old.labels) == list(new.labels)
    # the truth has gained objects since (loads, true_terms); the scenario's hash follows the
    # schema (new fields with defaults): everything the old file has is the same
    def same_era(truth):
        prov = {k: v for k, v in truth["provenance"].items() if k != "scenario_sha256"}
        return {**{k: truth[k] for k in old.truth if k != "provenance"}, "provenance": prov}

    assert same_era(old.truth) == same_era(new.truth)


def test_every_single_bit_flip_is_refused_or_harmless(clean, tmp_path):
    """A flip anywhere: refused, or (outside what is read, e.g. an index) the same data."""
    data = clean.read_bytes()
    ref = read_dataset(clean)
    rng = np.random.default_rng(5)
    p = tmp_path / "m.mcap"
    outcomes = {"refused": 0, "same": 0}
    for pos in rng.choice(len(data), size=150, replace=False):
        b = bytearray(data)
        b[pos] ^= 1 << int(rng.integers(8))
        p.write_bytes(bytes(b))
        try:
            ds = read_dataset(p)
        except ArmcalError:
            outcomes["refused"] += 1
            continue
        assert np.array_equal(ds.measured, ref.measured) and ds.truth == ref.truth
        assert ds.scenario == ref.scenario and list(ds.labels) == list(ref.labels)
        outcomes["same"] += 1
    assert outcomes["refused"] > 100
