"""A hardened XML reader that keeps line numbers.

No DTD, no entity declarations, no external entities (billion-laughs and XXE are refused before any
expansion), so a parameters file cannot make the reader fetch or expand anything. Elements are
``xml.etree.ElementTree.Element``; ``line_of(element)`` gives the 1-based source line.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
import xml.parsers.expat as expat
from pathlib import Path

from carparam.errors import InputFileError

__all__ = ["parse_xml", "XmlDocument"]


class XmlDocument:
    """A parsed XML file: its root element, path and the source line of every element."""

    def __init__(self, root: ET.Element, path: str, lines: dict[int, int]):
        self.root = root
        self.path = path
        self._lines = lines

    def line_of(self, element: ET.Element) -> int | None:
        """1-based line where ``element`` starts (None if unknown)."""
        return self._lines.get(id(element))


def parse_xml(path: str | os.PathLike) -> XmlDocument:
    """Parse an XML file safely.

    Raises
    ------
    InputFileError
        File missing, malformed XML (with line and column), or a DTD / entity declaration.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputFileError("file not found", path) from None
    stack: list[ET.Element] = []
    lines: dict[int, int] = {}
    root: list[ET.Element] = []
    parser = expat.ParserCreate()

    def start(tag, attrs):
        el = ET.Element(tag, attrs)
        lines[id(el)] = parser.CurrentLineNumber
        if stack:
            stack[-1].append(el)
        else:
            root.append(el)
        stack.append(el)

    def end(tag):
        stack.pop()

    def chars(text):
        el = stack[-1]
        if len(el):
            last = el[-1]
            last.tail = (last.tail or "") + text
        else:
            el.text = (el.text or "") + text

    def refuse(*_args):
        raise _Refused(parser.CurrentLineNumber)

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    parser.StartDoctypeDeclHandler = refuse
    parser.EntityDeclHandler = refuse
    parser.ExternalEntityRefHandler = refuse
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    try:
        parser.Parse(data, True)
    except _Refused as exc:
        raise InputFileError("DTD or entity declaration found; parameters files may not declare entities "
                             "(refused for safety)", path, exc.line) from None
    except expat.ExpatError as exc:
        raise InputFileError(f"malformed XML: {expat.ErrorString(exc.code)} at column {exc.offset + 1}",
                             path, exc.lineno) from None
    if not root:
        raise InputFileError("no root element", path)
    return XmlDocument(root[0], str(path), lines)


class _Refused(Exception):
    def __init__(self, line):
        self.line = line
