"""MCAP datasets: write a simulated run, read it back.

Layout of a dataset file (profile ``armcal``):

* metadata ``armcal``: format_version, scenario (JSON of ``Scenario.to_dict()``), scenario
  name and sha256, seed, n_touches, versions (armcal, mujoco, numpy, python); for an arm read
  from a file (not the paper's 1P3R arm) also ``arm``: JSON of its identity (name, source,
  sha256, tool_link) and its joint ``columns`` (``<joint>_rad`` / ``<joint>_mm`` in chain
  order), the keys of the touches' joint objects;
* metadata ``armcal.truth``: ``json`` = the TRUTH.json content (see :mod:`sim.truth`);
* metadata ``armcal.integrity`` (format 2): SHA-256 of the canonical JSON of the ``armcal``
  record, of the truth and of its ``artifacts_input`` (metadata records lie outside the
  chunks, so no chunk CRC covers them), and of the ``/probe`` payloads (:func:`probe_sha256`);
* ``/probe``: one JSON message per touch (schema ``armcal.ProbeTouch``, encoding jsonschema),
  file units (mm, rad, um, N); log time = (touch index + 1) s;
* ``/tf`` (foxglove.FrameTransforms) and ``/scene`` (foxglove.SceneUpdate): visualisation.

No wall-clock time is written, so the same scenario and seed give a byte-identical file.

Integrity (docs/integrity.md): format 2 is written with chunk, data-section and summary CRCs,
and read in one sequential pass that checks every CRC present and the metadata and touch
checksums; any mismatch raises ArmcalError naming the file and the damaged part. Since the
touches carry their own checksum, a file another MCAP writer re-wrote (other chunking or
compression, CRCs left out -- a zero CRC means "not computed" in MCAP) reads when its content
checks out; a format-2 file from before ``probe_sha256`` still needs its CRCs.
Format 1 files (no data-section CRC, no metadata checksums) still read, with an
:class:`IntegrityWarning`.
"""

from __future__ import annotations

import hashlib
import io
import json
import platform
import struct
import warnings
import zlib
from dataclasses import dataclass
from importlib import metadata as importlib_metadata

import numpy as np
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from armcal.calib.errors import ArmcalError
from armcal.calib.io.atomic import atomic_write_bytes
from armcal.calib.io.data import ProbeData
from armcal.calib.io.inputs import parse_json, read_bytes
from armcal.calib.io.joints import JOINT_COLUMNS
from armcal.calib.units import JOINT_FILE_PER_SI, joints_from_file, joints_to_file

from .truth import canonical_sha256, truth_checksums

FORMAT_VERSION = "2"
#: format versions this reader understands; "1" has no data-section CRC and no checksums
READABLE_VERSIONS = ("1", "2")
TOPIC_PROBE = "/probe"
SECOND = 1_000_000_000

_VEC3 = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}


def _joints_schema(columns) -> dict:
    return {"type": "object", "additionalProperties": False, "required": list(columns),
            "properties": {c: {"type": "number"} for c in columns}}


_JOINTS = _joints_schema(JOINT_COLUMNS)
PROBE_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "armcal.ProbeTouch",
    "description": "One simulated touch of a 1P3R arm. measured: encoder readings; true_joints:"
    " ideal readings; tip_mm: true probe-ball centre; deflection_um: tip minus"
    " the rigid arm's probe centre at the same joints; force_n: reaction on the"
    " probe; normal: outward surface normal.",
    "type": "object",
    "additionalProperties": False,
    "required": [
        "index",
        "artifact",
        "kind",
        "measured",
        "true_joints",
        "column_travel_mm",
        "tip_mm",
        "deflection_um",
        "force_n",
        "normal",
        "iterations",
    ],
    "properties": {
        "index": {"type": "integer", "minimum": 0},
        "artifact": {"type": "string", "minLength": 1},
        "kind": {"enum": ["sphere", "point"]},
        "measured": _JOINTS,
        "true_joints": _JOINTS,
        "column_travel_mm": {"type": "number"},
        "tip_mm": _VEC3,
        "deflection_um": _VEC3,
        "force_n": _VEC3,
        "normal": _VEC3,
        "iterations": {"type": "integer", "minimum": 0},
    },
}


def _versions() -> dict:
    def v(name):
        try:
            return importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            return "unknown"

    return {
        "armcal": v("armcal"),
        "mujoco": v("mujoco"),
        "numpy": v("numpy"),
        "mcap": v("mcap"),
        "python": platform.python_version(),
    }


def probe_schema(columns) -> dict:
    """The /probe message schema of a dataset whose joint columns are ``columns``."""
    if tuple(columns) == JOINT_COLUMNS:
        return PROBE_SCHEMA
    props = {**PROBE_SCHEMA["properties"], "measured": _joints_schema(columns),
             "true_joints": _joints_schema(columns)}
    return {**PROBE_SCHEMA, "description": PROBE_SCHEMA["description"].replace(
        "a 1P3R arm", "a serial arm (joint columns in chain order)"), "properties": props}


def timed_schema(schema: dict) -> dict:
    """``schema`` (a /probe message schema) with the touch's time stamp ``time_s`` (written
    when the scenario has a thermal drift: the time the temperature follows;
    docs/simulation.md)."""
    d = json.loads(json.dumps(schema))
    d["required"].append("time_s")
    d["properties"]["time_s"] = {"type": "number", "minimum": 0}
    return d


def joint_layout(world) -> tuple[tuple[str, ...], np.ndarray]:
    """(joint columns, file units per SI unit) of a world's arm (the 1P3R arm's, or an arm
    file's ``<joint>_rad`` / ``<joint>_mm`` in chain order)."""
    arm = getattr(world, "chain", None)
    if arm is None:
        return JOINT_COLUMNS, JOINT_FILE_PER_SI
    return tuple(arm.arm.columns), arm.arm.file_per_si


def _joints(q, layout=(JOINT_COLUMNS, JOINT_FILE_PER_SI)) -> dict:
    columns, factors = layout
    return {c: float(x) for c, x in zip(columns, joints_to_file(q, factors), strict=True)}


def touch_message(rec, layout=(JOINT_COLUMNS, JOINT_FILE_PER_SI),
                  with_time: bool = False) -> dict:
    if with_time:
        return {**touch_message(rec, layout), "time_s": float(rec.time)}
    return {
        "index": int(rec.index),
        "artifact": rec.label,
        "kind": rec.kind,
        "measured": _joints(rec.measured, layout),
        "true_joints": _joints(rec.joints_true, layout),
        "column_travel_mm": float(rec.travel * 1e3),
        "tip_mm": [float(v) for v in rec.tip * 1e3],
        "deflection_um": [float(v) for v in rec.deflection * 1e6],
        "force_n": [float(v) for v in rec.force],
        "normal": [float(v) for v in rec.normal],
        "iterations": int(rec.iterations),
    }


def dataset_bytes(result, foxglove: bool = True) -> bytes:
    """The MCAP file content (format 2) of a :class:`sim.probing.SimResult`."""
    world = result.world
    layout = joint_layout(world)
    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.ZSTD, enable_crcs=True, enable_data_crcs=True)
    w.start(profile="armcal", library="armcal-sim")
    sc = world.scenario
    head = {
        "format_version": FORMAT_VERSION,
        "scenario": json.dumps(sc.to_dict(), sort_keys=True),
        "scenario_name": sc.name,
        "scenario_sha256": sc.content_hash(),
        "seed": str(world.seed),
        "n_touches": str(len(result.touches)),
        "versions": json.dumps(_versions(), sort_keys=True),
    }
    if layout[0] != JOINT_COLUMNS:
        head["arm"] = json.dumps({**world.arm.identity(), "columns": list(layout[0])},
                                 sort_keys=True)
    truth_json = json.dumps(result.truth(), allow_nan=False)
    timed = getattr(world, "thermal", None) is not None  # time stamps matter: write them
    payloads = [json.dumps(touch_message(rec, layout, timed), allow_nan=False).encode()
                for rec in result.touches]
    w.add_metadata("armcal", head)
    w.add_metadata("armcal.truth", {"json": truth_json})
    w.add_metadata("armcal.integrity", {**_checksums(head, json.loads(truth_json)),
                                        "probe_sha256": probe_sha256(payloads)})
    schema = w.register_schema("armcal.ProbeTouch", "jsonschema",
                               json.dumps(timed_schema(probe_schema(layout[0])) if timed
                                          else probe_schema(layout[0])).encode())
    ch = w.register_channel(TOPIC_PROBE, "json", schema)
    fox = None
    if foxglove:
        from .foxglove import FoxgloveChannels

        fox = FoxgloveChannels(w, world)
        fox.artifacts(0)
    for i, (rec, payload) in enumerate(zip(result.touches, payloads, strict=True)):
        t = (i + 1) * SECOND
        w.add_message(ch, t, payload, t, i)
        if fox:
            fox.touch(t, rec)
    w.finish()
    return buf.getvalue()


def probe_sha256(payloads) -> str:
    """SHA-256 of the ``/probe`` message payloads in file order (each preceded by its
    length, 8 bytes little-endian): the touches, checked whatever the file's chunking,
    compression or CRCs (a file rewritten by another MCAP writer reads if they match)."""
    h = hashlib.sha256()
    for p in payloads:
        h.update(struct.pack("<Q", len(p)))
        h.update(p)
    return h.hexdigest()


def _checksums(head: dict, truth: dict) -> dict:
    """The ``armcal.integrity`` record: checksums of the metadata records (canonical JSON)."""
    return {"algorithm": "sha256 of canonical JSON (sorted keys, separators ',' ':')",
            "armcal_sha256": canonical_sha256(head), **truth_checksums(truth)}


def write_dataset(path, result, foxglove: bool = True) -> None:
    """Write ``result`` to ``path`` atomically."""
    atomic_write_bytes(path, dataset_bytes(result, foxglove))


# --------------------------------------------------------------------------------- reading
@dataclass(frozen=True)
class Dataset:
    """A dataset read back (SI arrays, N touches).

    labels (N,), kinds (N,), measured / joints_true (N, n) (the 1P3R arm: d0 [m], theta
    [rad]; an arm file: its joints in chain order, SI), travel (N,) [m], tips / deflections
    (N, 3) [m], forces (N, 3) [N], normals (N, 3), truth: the TRUTH.json dict, scenario: the
    scenario dict, seed, versions; arm: the arm file's identity and joint ``columns`` (None:
    the 1P3R arm).
    """

    path: str
    scenario: dict
    seed: int
    versions: dict
    truth: dict
    labels: np.ndarray
    kinds: np.ndarray
    measured: np.ndarray
    joints_true: np.ndarray
    travel: np.ndarray
    tips: np.ndarray
    deflections: np.ndarray
    forces: np.ndarray
    normals: np.ndarray
    iterations: np.ndarray
    channels: tuple[str, ...]
    arm: dict | None = None
    times: np.ndarray | None = None  # (N,) time stamps [s] when the file carries them

    @property
    def columns(self) -> tuple[str, ...]:
        """The joint columns of the dataset's arm, in chain order."""
        return JOINT_COLUMNS if self.arm is None else tuple(self.arm["columns"])

    def __len__(self) -> int:
        return len(self.labels)

    @property
    def probes(self) -> ProbeData:
        return ProbeData(self.labels, self.measured, self.path, time_s=self.times)

    def scenario_config(self):
        from armcal.scenarios.schema import scenario_from_dict

        return scenario_from_dict(self.scenario, f"{self.path}: metadata armcal.scenario")


@dataclass(frozen=True)
class ArmColumns:
    """A dataset's joint columns and their file units per SI unit (what the probe and joints
    CSV writers take as an arm: ``columns``, ``file_per_si``)."""

    columns: tuple[str, ...]
    file_per_si: np.ndarray

    @staticmethod
    def of(ds: Dataset) -> ArmColumns:
        return ArmColumns(ds.columns, _file_per_si(ds.columns))


class IntegrityWarning(UserWarning):
    """A file was read whose integrity cannot be checked (an old format without checksums)."""


def _bad(path, what) -> ArmcalError:
    return ArmcalError(f"{path}: {what}")


def read_dataset(path) -> Dataset:
    """Read a dataset, checking every CRC and checksum; a corrupted, truncated or foreign
    file raises ArmcalError naming the file and what is damaged."""
    path = str(path)
    rec = _read_records(path)
    scenario, truth, seed, versions, n = _parse_metadata(path, rec.meta)
    arm = _parse_arm(path, rec.meta["armcal"])
    if len(rec.messages) != n:
        raise _bad(path, f"{TOPIC_PROBE}: {len(rec.messages)} messages, metadata says {n} "
                         "(truncated?)")
    columns = JOINT_COLUMNS if arm is None else tuple(arm["columns"])
    labels, kinds, arr = _parse_touches(path, rec.messages, columns)
    meas, true, travel, tips, defl, force, normal, iters = arr
    factors = JOINT_FILE_PER_SI if arm is None else _file_per_si(columns)
    return Dataset(
        path, scenario, seed, versions, truth, labels, kinds,
        joints_from_file(meas, factors), joints_from_file(true, factors), travel * 1e-3,
        tips * 1e-3, defl * 1e-6, force, normal, iters.astype(int), rec.channels, arm,
        _times(path, rec.messages),
    )


def _times(path: str, msgs: list[bytes]) -> np.ndarray | None:
    """(N,) the messages' ``time_s`` [s], or None when the file has none."""
    first = parse_json(msgs[0].decode("utf-8"), f"{path}: {TOPIC_PROBE} message 0")
    if "time_s" not in first:
        return None
    try:
        t = np.array([parse_json(m.decode("utf-8"), path)["time_s"] for m in msgs], float)
    except (KeyError, TypeError, ValueError) as e:
        raise _bad(path, f"{TOPIC_PROBE}: time_s: bad or missing ({e})") from None
    if not np.all(np.isfinite(t)):
        raise _bad(path, f"{TOPIC_PROBE}: time_s: non-finite value")
    return t


def _file_per_si(columns) -> np.ndarray:
    """File units per SI unit of joint columns: 1000 for ``*_mm``, 1 for ``*_rad``."""
    return np.array([1e3 if c.endswith("_mm") else 1.0 for c in columns])


def _parse_arm(path: str, head: dict) -> dict | None:
    """The ``arm`` record of the metadata (an arm file's identity and columns), or None."""
    if "arm" not in head:
        return None
    arm = parse_json(head["arm"], f"{path}: metadata armcal.arm")
    cols = arm.get("columns") if isinstance(arm, dict) else None
    if not (isinstance(cols, list) and cols and all(
            isinstance(c, str) and (c.endswith("_rad") or c.endswith("_mm")) for c in cols)):
        raise _bad(path, "metadata armcal.arm: expected an object with 'columns': "
                         "<joint>_rad / <joint>_mm names")
    return arm


@dataclass
class _Records:
    """What one sequential pass over an MCAP file found."""

    header: Header | None = None
    meta: dict | None = None  # {name: {key: value}}
    messages: list | None = None  # raw /probe payloads, in file order
    channels: tuple = ()
    chunk_crcs: list | None = None  # uncompressed CRC of every chunk
    data_crc: int | None = None  # DataEnd.data_section_crc
    footer: Footer | None = None


#: a chunk may not claim to decompress to more than this (a damaged size field must not
#: make the reader allocate gigabytes)
_MAX_CHUNK_RATIO, _MAX_CHUNK_BYTES = 1000, 1 << 30


def _read_records(path: str) -> _Records:
    """Every record of the file in one non-seeking pass, validating chunk and data-section
    CRCs (mcap's StreamReader) and the summary CRC; then the format's own checks."""
    data = read_bytes(path, "MCAP")
    try:
        rec = _scan(data)
        if rec.footer is None:
            raise ValueError("no footer record")
        _check_summary_crc(data, rec.footer)
    except CRCValidationError as e:
        part = "a chunk of messages" if isinstance(e.record, Chunk) else "the data section"
        raise _bad(path, f"corrupted: CRC mismatch in {part} (the file was damaged after it "
                         "was written)") from None
    except ArmcalError as e:
        raise _bad(path, f"corrupted: {e}") from None
    except Exception as e:  # mcap and zstandard raise many types on damaged input
        raise _bad(path, f"not a readable MCAP dataset (corrupted or truncated: "
                         f"{type(e).__name__}: {e})") from None
    if rec.header.profile != "armcal" or "armcal" not in rec.meta \
            or "armcal.truth" not in rec.meta:
        raise _bad(path, "not an armcal dataset (missing profile or armcal metadata)")
    _check_integrity(path, rec)
    return rec


def _scan(data: bytes) -> _Records:
    rec = _Records(meta={}, messages=[], chunk_crcs=[])
    topics: dict[int, str] = {}
    reader = StreamReader(io.BytesIO(data), emit_chunks=True, validate_crcs=True,
                          record_size_limit=len(data))
    for r in reader.records:
        if isinstance(r, Chunk):
            if r.uncompressed_size > min(_MAX_CHUNK_BYTES,
                                         _MAX_CHUNK_RATIO * len(r.data) + 4096):
                raise ArmcalError(f"a chunk claims {r.uncompressed_size} bytes "
                                  f"uncompressed from {len(r.data)}")
            rec.chunk_crcs.append(r.uncompressed_crc)
            inner = breakup_chunk(r, validate_crc=True)
        else:
            inner = [r]
        for x in inner:
            if isinstance(x, Channel):
                topics[x.id] = x.topic
            elif isinstance(x, Message) and topics.get(x.channel_id) == TOPIC_PROBE:
                rec.messages.append(x.data)
        if isinstance(r, Header):
            rec.header = r
        elif isinstance(r, Metadata):
            rec.meta[r.name] = dict(r.metadata)
        elif isinstance(r, DataEnd):
            rec.data_crc = r.data_section_crc
        elif isinstance(r, Footer):
            rec.footer = r
    if rec.header is None:
        raise ValueError("no header record")
    rec.channels = tuple(sorted(set(topics.values())))
    return rec


def _check_summary_crc(data: bytes, footer: Footer) -> None:
    """The footer's CRC of the summary section (which this reader does not otherwise use)."""
    end = len(data) - 8 - 4  # up to the footer's summary_crc field, before the closing magic
    if footer.summary_start and footer.summary_crc:
        if not 0 < footer.summary_start <= end:
            raise ArmcalError("the footer points outside the file")
        got = zlib.crc32(data[footer.summary_start:end])
        if got != footer.summary_crc:
            raise ArmcalError("CRC mismatch in the summary section")
    if struct.unpack_from("<I", data, end)[0] != footer.summary_crc:  # pragma: no cover
        raise ArmcalError("footer record is not at the end of the file")


def _check_integrity(path: str, rec: _Records) -> None:
    """Format 2: every CRC present (non-zero) and the metadata checksums match.
    Format 1: read as it is, with an IntegrityWarning."""
    version = rec.meta["armcal"].get("format_version")
    if version not in READABLE_VERSIONS:
        raise _bad(path, f"dataset format_version {version!r}: this armcal reads "
                         f"{', '.join(READABLE_VERSIONS)} (a newer armcal wrote it?)")
    if version == "1":
        warnings.warn(f"{path}: dataset format 1 carries no checksums: its metadata (truth, "
                      "artifacts) cannot be checked for damage; simulate again to get a "
                      "checked file", IntegrityWarning, stacklevel=3)
        return
    stored = rec.meta.get("armcal.integrity")
    if stored is None:
        raise _bad(path, "corrupted: metadata armcal.integrity (checksums) is missing")
    if "probe_sha256" in stored:  # the touches are checked: CRCs are optional (MCAP spec)
        if stored["probe_sha256"] != probe_sha256(rec.messages):
            raise _bad(path, f"corrupted: checksum mismatch in the {TOPIC_PROBE} messages "
                             "(the touches)")
    else:  # written before probe_sha256: the chunk CRCs are what covers the touches
        missing = [what for what, crc in (("data section", rec.data_crc),
                                          ("summary section", rec.footer.summary_crc))
                   if not crc]
        if not rec.chunk_crcs or not all(rec.chunk_crcs):
            missing.append("chunk")
        if missing:
            raise _bad(path, f"corrupted: zero (missing) CRC of the {', '.join(missing)} in "
                             "a format-2 dataset")
    truth = parse_json(rec.meta["armcal.truth"].get("json", ""),
                       f"{path}: metadata armcal.truth")
    if not isinstance(truth, dict):
        raise _bad(path, "corrupted: metadata armcal.truth is not a JSON object")
    got = {"armcal_sha256": canonical_sha256(rec.meta["armcal"]), **truth_checksums(truth)}
    names = {"armcal_sha256": "metadata armcal (scenario, seed, counts)",
             "truth_sha256": "metadata armcal.truth (the ground truth)",
             "artifacts_input_sha256": "metadata armcal.truth: artifacts_input (the probed "
                                       "artifacts)"}
    bad = [names[k] for k in names if stored.get(k) != got[k]]
    if bad:
        raise _bad(path, f"corrupted: checksum mismatch in {'; '.join(bad)}")


def _parse_metadata(path: str, meta: dict):
    """(scenario dict, truth dict, seed, versions, n_touches) from the metadata records."""
    m = meta["armcal"]
    try:
        scenario = parse_json(m["scenario"], f"{path}: metadata armcal.scenario")
        truth = parse_json(meta["armcal.truth"]["json"], f"{path}: metadata armcal.truth")
        versions = parse_json(m.get("versions", "{}"), f"{path}: metadata armcal.versions")
        seed, n = int(m["seed"]), int(m["n_touches"])
    except (KeyError, ValueError) as e:
        if isinstance(e, ArmcalError):
            raise
        raise _bad(path, f"metadata armcal: bad or missing field ({e})") from None
    for name, v in (("scenario", scenario), ("truth", truth), ("versions", versions)):
        if not isinstance(v, dict):
            raise _bad(path, f"metadata armcal.{name}: expected a JSON object")
    if not isinstance(truth.get("artifacts_input"), dict):
        raise _bad(path, "metadata armcal.truth: artifacts_input: expected a JSON object")
    if seed < 0 or n < 0:
        raise _bad(path, "metadata armcal: seed and n_touches must be >= 0")
    return scenario, truth, seed, versions, n


#: the numeric fields of a /probe message, in the order _parse_touches returns them
_NUMERIC = ("measured", "true_joints", "column_travel_mm", "tip_mm", "deflection_um", "force_n",
            "normal", "iterations")


#: (N, k) shape of each numeric field (k = 0: a scalar per touch; joints: the arm's)
_WIDTH = {"measured": 4, "true_joints": 4, "column_travel_mm": 0, "tip_mm": 3,
          "deflection_um": 3, "force_n": 3, "normal": 3, "iterations": 0}


def _touch_row(path: str, i: int, raw: bytes, columns=JOINT_COLUMNS) -> tuple:
    """(artifact, kind, numeric fields in _NUMERIC order) of /probe message ``i``."""
    where = f"{path}: {TOPIC_PROBE} message {i}"
    try:
        d = parse_json(raw.decode("utf-8"), where)
        if d["index"] != i:
            raise ValueError(f"index {d['index']!r}, expected {i} (out of order?)")
        if not isinstance(d["artifact"], str) or not d["artifact"]:
            raise ValueError("artifact: expected a label")
        if d["kind"] not in ("sphere", "point"):
            raise ValueError(f"kind {d['kind']!r}")
        d["measured"] = [d["measured"][c] for c in columns]
        d["true_joints"] = [d["true_joints"][c] for c in columns]
        return (d["artifact"], d["kind"], *(d[k] for k in _NUMERIC))
    except ArmcalError:
        raise
    except (ValueError, KeyError, TypeError) as e:
        raise ArmcalError(f"{where}: bad or missing field ({e})") from None


def _parse_touches(path: str, msgs: list[bytes], columns=JOINT_COLUMNS):
    """(labels (N,), kinds (N,), [numeric arrays in _NUMERIC order, file units])."""
    rows = [_touch_row(path, i, raw, columns) for i, raw in enumerate(msgs)]
    width = {**_WIDTH, "measured": len(columns), "true_joints": len(columns)}
    if not rows:
        raise _bad(path, f"{TOPIC_PROBE}: no touches")
    cols = list(zip(*rows, strict=True))
    arr = []
    for name, c in zip(_NUMERIC, cols[2:], strict=True):
        try:
            a = np.array(c, dtype=float)
        except (ValueError, TypeError) as e:
            raise _bad(path, f"{TOPIC_PROBE}: {name}: non-numeric value ({e})") from None
        want = (len(rows), width[name]) if width[name] else (len(rows),)
        if a.shape != want:
            raise _bad(path, f"{TOPIC_PROBE}: {name}: shape {a.shape}, expected {want}")
        if not np.all(np.isfinite(a)):
            raise _bad(path, f"{TOPIC_PROBE}: {name}: non-finite value")
        arr.append(a)
    return np.array(cols[0], dtype=object), np.array(cols[1], dtype=object), arr
