"""Reading an XML arm file safely: bounded size, regular files only, no entities, no network.

Every XML arm file (URDF, MJCF) is read through :func:`read_xml`: the bytes by
:func:`armcal.calib.io.inputs.read_bytes` (size limit, regular file), parsed by defusedxml,
which refuses entity declarations (so no "billion laughs" expansion and no external entity
is ever resolved) and never opens a URL. Anything that is not well-formed XML is one line.

:func:`load_mjcf` compiles an MJCF with MuJoCo from those bytes and from every file the model
names (``<include file=...>``, nested includes, ``<mesh file=...>``, textures, height fields,
skins), each read the same way (a mesh or other asset: up to 256 MiB) and handed to MuJoCo as
its assets, so that MuJoCo never opens a file itself: a FIFO or a device named by the model
is refused at once, never waited on. :func:`load_urdf` gives a URDF to yourdfpy the same way
(from the checked bytes; its log lines folded into the one-line error).
"""

from __future__ import annotations

import hashlib
import io
import logging
import xml.etree.ElementTree as ET
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import defusedxml
import defusedxml.ElementTree as SafeET

from armcal.calib.errors import ArmcalError
from armcal.calib.io.inputs import read_bytes


@dataclass(frozen=True)
class XmlFile:
    """A parsed XML file: its root element, text (UTF-8), and the sha256 of its bytes."""

    path: str
    root: ET.Element
    text: str
    sha256: str


def parse_xml(data: bytes, path: str) -> ET.Element:
    """The root element of ``data``; ArmcalError (one line) when it is not XML or declares
    entities."""
    try:
        return SafeET.fromstring(data, forbid_dtd=False, forbid_entities=True,
                                 forbid_external=True)
    except defusedxml.EntitiesForbidden:
        raise ArmcalError(f"{path}: declares XML entities, which armcal refuses (entity "
                          "expansion); remove the <!ENTITY> declarations") from None
    except defusedxml.DefusedXmlException as e:
        raise ArmcalError(f"{path}: refused XML construct ({type(e).__name__})") from None
    except ET.ParseError as e:
        raise ArmcalError(f"{path}: not XML ({e})") from None


def read_xml(path) -> XmlFile:
    """Read and parse the XML file ``path`` (see the module docstring)."""
    data = read_bytes(path, "XML")
    root = parse_xml(data, str(path))
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ArmcalError(f"{path}: not UTF-8 text") from None
    return XmlFile(str(path), root, text, hashlib.sha256(data).hexdigest())


#: MJCF elements whose ``file*`` attributes name assets, and the compiler folder of each
_ASSET_DIRS = {"mesh": "meshdir", "skin": "meshdir", "texture": "texturedir",
               "hfield": "assetdir", "model": "assetdir"}
#: at most this many files (includes and assets) per model
MAX_FILES = 10_000


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


def _compiler_dirs(roots) -> dict[str, str]:
    dirs = {"meshdir": "", "texturedir": "", "assetdir": ""}
    for root in roots:
        for c in root.iter("compiler"):
            if c.get("assetdir") is not None:
                dirs.update(meshdir=c.get("assetdir"), texturedir=c.get("assetdir"),
                            assetdir=c.get("assetdir"))
            for k in ("meshdir", "texturedir"):
                if c.get(k) is not None:
                    dirs[k] = c.get(k)
    return dirs


def _includes(main: Path, root: ET.Element) -> tuple[list[ET.Element], dict[str, bytes]]:
    """(XML roots of the model and of every file it includes, {name: bytes} of the
    includes), includes of includes too; names are relative to the model's folder."""
    roots, files = [root], {}
    todo = [e.get("file") for e in root.iter("include")]
    while todo:
        name = todo.pop()
        if name is None or name in files:
            continue
        if len(files) >= MAX_FILES:
            raise ArmcalError(f"{main}: includes more than {MAX_FILES} files")
        inc = read_xml(main.parent / name)
        files[name] = inc.text.encode("utf-8")
        roots.append(inc.root)
        todo += [e.get("file") for e in inc.root.iter("include")]
    return roots, files


def mjcf_assets(path, root: ET.Element) -> dict[str, bytes]:
    """{name MuJoCo looks up: bytes} of every file the MJCF ``path`` (parsed: ``root``)
    names, includes and assets, each read defensively (see the module docstring)."""
    main = Path(path)
    roots, assets = _includes(main, root)
    dirs = _compiler_dirs(roots)
    for r in roots:
        for el in r.iter():
            tag = el.tag if isinstance(el.tag, str) else ""
            for attr, name in el.attrib.items():
                if not attr.startswith("file") or tag in ("include", "compiler") or not name:
                    continue
                sub = dirs.get(_ASSET_DIRS.get(tag, "assetdir"), "")
                key = str(Path(sub) / name) if sub else name
                if key not in assets:
                    if len(assets) >= MAX_FILES:
                        raise ArmcalError(f"{main}: names more than {MAX_FILES} files")
                    p = Path(key) if Path(key).is_absolute() else main.parent / key
                    assets[key] = read_bytes(p, "mesh")
    return assets


def load_mjcf(path):
    """(``mujoco.MjModel``, :class:`XmlFile`) of the MJCF file ``path``, compiled from its
    checked bytes and the files it names (see the module docstring); ArmcalError (one line)
    when it is not a loadable MJCF."""
    import mujoco

    xml = read_xml(path)
    if xml.root.tag != "mujoco":
        raise ArmcalError(f"{path}: not an MJCF (root element <{xml.root.tag}>)")
    assets = mjcf_assets(path, xml.root)
    try:
        return mujoco.MjModel.from_xml_string(xml.text, assets), xml
    except Exception as e:  # mujoco raises ValueError with its parser's message
        raise ArmcalError(f"{path}: not a loadable MJCF ({_one_line(e)})") from None


@contextmanager
def _captured_log(name: str):
    """Log records of logger ``name`` collected in a list instead of printed on stderr."""
    records: list[str] = []

    class Collect(logging.Handler):
        def emit(self, record):
            records.append(record.getMessage())

    logger = logging.getLogger(name)
    handler, propagate = Collect(logging.WARNING), logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        yield records
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def load_urdf(path) -> tuple[object, XmlFile]:
    """(``yourdfpy.URDF``, :class:`XmlFile`) of the URDF file ``path``, from its checked
    bytes (no meshes loaded); ArmcalError (one line) when it is not a loadable URDF."""
    try:
        import yourdfpy
    except ImportError:
        raise ArmcalError(f"{path}: reading a URDF needs yourdfpy (pip install 'armcal[urdf]')"
                          ) from None
    xml = read_xml(path)
    with _captured_log("yourdfpy") as log:
        try:
            robot = yourdfpy.URDF.load(io.BytesIO(xml.text.encode("utf-8")), load_meshes=False,
                                       build_collision_scene_graph=False,
                                       mesh_dir=str(Path(path).parent))
        except Exception as e:  # lxml / yourdfpy parse errors
            why = "; ".join([*log, _one_line(e)])
            raise ArmcalError(f"{path}: not a loadable URDF ({_one_line(why)})") from None
    return robot, xml
