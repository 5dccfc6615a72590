"""Reading an XML arm file safely: bounded size, regular files only, no entities, no network.

Every XML arm file (URDF, MJCF) is read through :func:`read_xml`: the bytes by
:func:`armcal.calib.io.inputs.read_bytes` (size limit, regular file), parsed by defusedxml,
which refuses entity declarations (so no "billion laughs" expansion and no external entity
is ever resolved) and never opens a URL. Anything that is not well-formed XML is one line.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass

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
