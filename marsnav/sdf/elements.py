"""XML elements with line numbers, and error messages that name the offending element.

Every error the reader raises reads ``file: <model name='m'>/<link name='l'>/<pose>: what is
wrong (line N)``: :class:`Context` carries that path down the tree.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from xml.parsers import expat

import numpy as np

from marsnav.sdf.frames import Transform, rotation_quat, rotation_rpy
from marsnav.sdf.schema import SdfError

# --- XML with line numbers ----------------------------------------------------------------------

class Document:
    """The element tree plus the line every element starts on (xml.etree does not keep it)."""

    def __init__(self, text: str, source: str) -> None:
        self.source = source
        self._lines: dict[int, int] = {}
        parser = expat.ParserCreate()
        builder = ET.TreeBuilder()

        def start(tag: str, attrs: dict[str, str]) -> None:
            element = builder.start(tag, attrs)
            self._lines[id(element)] = parser.CurrentLineNumber

        parser.StartElementHandler = start
        parser.EndElementHandler = builder.end
        parser.CharacterDataHandler = builder.data
        try:
            parser.Parse(text, True)
        except expat.ExpatError as error:
            raise SdfError(f"{source}:{error.lineno}: not well-formed XML: "
                           f"{expat.ErrorString(error.code)} (line {error.lineno}, column {error.offset})") from None
        self.root = builder.close()

    def line(self, element: ET.Element) -> int | None:
        return self._lines.get(id(element))


def element_label(element: ET.Element, attribute: str | None = None) -> str:
    """``<link name='chassis'>`` (or ``<pose relative_to='x'>`` with ``attribute``)."""
    if attribute is None:
        attribute = "name" if "name" in element.attrib else None
    if attribute is not None and attribute in element.attrib:
        return f"<{element.tag} {attribute}='{element.attrib[attribute]}'>"
    return f"<{element.tag}>"


class Context:
    """Where we are in the document: builds the error messages."""

    def __init__(self, doc: Document, path: str = "") -> None:
        self.doc = doc
        self.path = path

    def child(self, element: ET.Element, attribute: str | None = None) -> Context:
        label = element_label(element, attribute)
        return Context(self.doc, f"{self.path}/{label}" if self.path else label)

    def error(self, message: str, element: ET.Element | None = None) -> SdfError:
        line = self.doc.line(element) if element is not None else None
        suffix = f" (line {line})" if line is not None else ""
        return SdfError(f"{self.doc.source}: {self.path}: {message}{suffix}")


def floats(ctx: Context, element: ET.Element, count: int | tuple[int, ...]) -> tuple[float, ...]:
    counts = (count,) if isinstance(count, int) else count
    want = "a number" if counts == (1,) else f"{' or '.join(map(str, counts))} numbers"
    text = (element.text or "").split()
    try:
        values = tuple(float(t) for t in text)
    except ValueError:
        raise ctx.error(f"expected {want}, got {(element.text or '').strip()!r}", element) from None
    if len(values) not in counts:
        raise ctx.error(f"expected {want}, got {len(values)}: {(element.text or '').strip()!r}", element)
    if not all(math.isfinite(v) for v in values):
        raise ctx.error(f"expected finite numbers, got {(element.text or '').strip()!r}", element)
    return values


def number(ctx: Context, parent: ET.Element, tag: str, default: float) -> float:
    element = parent.find(tag)
    if element is None:
        return default
    return floats(ctx.child(element), element, 1)[0]


def flag(ctx: Context, parent: ET.Element, tag: str, default: bool) -> bool:
    element = parent.find(tag)
    if element is None:
        return default
    text = (element.text or "").strip().lower()
    if text in ("true", "1"):
        return True
    if text in ("false", "0"):
        return False
    raise ctx.child(element).error(f"expected true or false, got {text!r}", element)


def pose_element(ctx: Context, parent: ET.Element) -> tuple[Transform, str | None, Context, ET.Element | None]:
    """The local pose of ``parent``, its ``relative_to`` (or None) and the pose's context."""
    element = parent.find("pose")
    if element is None:
        return Transform.identity(), None, ctx, None
    pctx = ctx.child(element, "relative_to")
    if not (element.text or "").strip():
        transform = Transform.identity()
    elif element.get("rotation_format", "euler_rpy") == "quat_xyzw":
        x, y, z, qx, qy, qz, qw = floats(pctx, element, 7)
        try:
            transform = Transform(rotation_quat(qx, qy, qz, qw), np.array([x, y, z]))
        except ValueError as error:
            raise pctx.error(str(error), element) from None
    elif element.get("rotation_format", "euler_rpy") == "euler_rpy":
        x, y, z, roll, pitch, yaw = floats(pctx, element, 6)
        if element.get("degrees", "false").lower() == "true":
            roll, pitch, yaw = (math.radians(a) for a in (roll, pitch, yaw))
        transform = Transform(rotation_rpy(roll, pitch, yaw), np.array([x, y, z]))
    else:
        raise pctx.error(f"unknown rotation_format {element.get('rotation_format')!r} "
                         "(expected euler_rpy or quat_xyzw)", element)
    relative_to = element.get("relative_to")
    return transform, (relative_to or None), pctx, element
