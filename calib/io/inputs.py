"""Reading input files defensively: regular files only, bounded size, strict decoding.

Every reader of a user file (CSV, JSON, TOML, MCAP, results, XML arm files and the meshes an
MJCF names) reads it through
:func:`read_bytes` or :func:`read_text`, so that a FIFO, a device (``/dev/zero``), a
directory or a file far larger than any real input is refused at once, with one line, instead
of being read for minutes, or forever. :func:`parse_json` is the one strict JSON parser:
duplicate keys, ``NaN``/``Infinity`` literals and nesting deeper than Python can recurse are
refused with the file's name (a duplicate key is the JSON form of a duplicate CSV column: the
last value would win silently).

The size limits (MiB, per kind of file) are far above any real input; the environment variable
``ARMCAL_MAX_INPUT_MIB`` replaces all of them.
"""

from __future__ import annotations

import json
import os
import stat

from ..errors import ArmcalError

#: largest accepted input per kind [MiB]
LIMITS_MIB = {"CSV": 256, "JSON": 64, "TOML": 4, "MCAP": 2048, "results": 1024, "XML": 64,
              "mesh": 256}
LIMIT_ENV = "ARMCAL_MAX_INPUT_MIB"
MIB = 1 << 20


def limit_bytes(kind: str) -> int:
    """The size limit of an input of ``kind`` [bytes] (``ARMCAL_MAX_INPUT_MIB`` overrides)."""
    env = os.environ.get(LIMIT_ENV)
    if env:
        try:
            mib = float(env)
        except ValueError:
            raise ArmcalError(f"{LIMIT_ENV}={env!r}: expected a size in MiB") from None
        if not mib > 0:
            raise ArmcalError(f"{LIMIT_ENV}={env!r}: expected a size in MiB > 0")
        return int(mib * MIB)
    return LIMITS_MIB[kind] * MIB


def _file_kind(mode: int) -> str:
    for test, name in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _too_big(path: str, kind: str, size: int, limit: int) -> ArmcalError:
    return ArmcalError(f"{path}: {size / MIB:.1f} MiB is more than the {limit / MIB:g} MiB "
                       f"accepted for a {kind} file (set {LIMIT_ENV} to raise the limit)")


def read_bytes(path: str | os.PathLike, kind: str) -> bytes:
    """The content of the regular file ``path``; ``kind`` (a key of :data:`LIMITS_MIB`) sets
    the size limit. Never blocks on a FIFO and never reads more than the limit + 1 byte."""
    path = str(path)
    limit = limit_bytes(kind)
    try:  # O_NONBLOCK: opening a FIFO must not wait for a writer
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise ArmcalError(f"{path}: cannot read file ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ArmcalError(f"{path}: is a directory, expected a {kind} file")
        if not stat.S_ISREG(st.st_mode):
            raise ArmcalError(f"{path}: is {_file_kind(st.st_mode)}, expected a regular "
                              f"{kind} file")
        if st.st_size > limit:
            raise _too_big(path, kind, st.st_size, limit)
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=True) as f:
            fd = -1
            data = f.read(limit + 1)
    except OSError as e:
        raise ArmcalError(f"{path}: cannot read file ({e.strerror})") from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > limit:  # grew while being read
        raise _too_big(path, kind, len(data), limit)
    return data


def decode_text(data: bytes, path: str, kind: str) -> str:
    """UTF-8 text (a leading byte-order mark is dropped); other encodings are refused."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ArmcalError(f"{path}: not UTF-8 text (byte {e.start}: {data[e.start]:#04x}); "
                          f"a {kind} file must be UTF-8") from None


def read_text(path: str | os.PathLike, kind: str) -> str:
    """:func:`read_bytes` decoded as UTF-8 (BOM dropped)."""
    return decode_text(read_bytes(path, kind), str(path), kind)


def parse_json(text: str, source: str, allow_nan: bool = False) -> object:
    """Strict JSON: duplicate keys, NaN/Infinity (unless ``allow_nan``) and nesting deeper
    than the interpreter's recursion limit raise ArmcalError naming ``source``."""

    def no_duplicates(pairs):
        out = {}
        for k, v in pairs:
            if k in out:
                raise ArmcalError(f"{source}: duplicate key {k!r} in a JSON object")
            out[k] = v
        return out

    def no_constant(name):
        raise ArmcalError(f"{source}: not valid JSON ({name} is not a JSON number)")

    try:
        return json.loads(text, object_pairs_hook=no_duplicates,
                          parse_constant=None if allow_nan else no_constant)
    except ArmcalError:
        raise
    except ValueError as e:  # JSONDecodeError, or an integer of more than 4300 digits
        raise ArmcalError(f"{source}: not valid JSON ({e})") from None
    except RecursionError:
        raise ArmcalError(f"{source}: not valid JSON for armcal (nested too deeply)") from None
