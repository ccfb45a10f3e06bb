"""A hardened XML reader that keeps line numbers, in linear time, parsed once per content.

No DTD, no entity declarations, no external entities (billion-laughs and XXE are refused before any
expansion), so a parameters file cannot make the reader fetch or expand anything. Elements are
``xml.etree.ElementTree.Element``; ``line_of(element)`` gives the 1-based source line.

Text is collected in lists and joined once per element (expat's ``buffer_text`` on), so the time
grows linearly with the file (``bench/bench_xml.py``). Documents are memoised on the resolved path
and the sha256 of the content: the same file read by several stages of one run is parsed once,
and an edited file is parsed again. A memoised document is shared: treat it as read-only.
"""

from __future__ import annotations

import hashlib
import os
import threading
import xml.etree.ElementTree as ET
import xml.parsers.expat as expat
from collections import OrderedDict
from pathlib import Path

from carparam.errors import InputFileError

__all__ = ["parse_xml", "parse_xml_bytes", "XmlDocument", "clear_xml_cache"]

#: Documents kept by :func:`parse_xml` (most recently used last).
_CACHE_SIZE = 8
_cache: OrderedDict[tuple[str, str], XmlDocument] = OrderedDict()
_cache_lock = threading.Lock()


class XmlDocument:
    """A parsed XML file: its root element, path, content sha256 and the source line of every element."""

    def __init__(self, root: ET.Element, path: str, lines: dict[int, int], sha256: str = ""):
        self.root = root
        self.path = path
        self.sha256 = sha256
        self._lines = lines

    def line_of(self, element: ET.Element) -> int | None:
        """1-based line where ``element`` starts (None if unknown)."""
        return self._lines.get(id(element))


def clear_xml_cache() -> None:
    """Forget every memoised document (tests, long-lived processes)."""
    with _cache_lock:
        _cache.clear()


def parse_xml(path: str | os.PathLike) -> XmlDocument:
    """Parse an XML file safely (memoised on resolved path + content sha256).

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    XmlDocument
        Shared between callers reading the same content: do not modify it.

    Raises
    ------
    InputFileError
        File missing or unreadable, malformed XML (with line and column), or a DTD / entity
        declaration.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputFileError("file not found", path) from None
    except IsADirectoryError:
        raise InputFileError("is a folder; expected an XML file", path) from None
    except OSError as exc:
        raise InputFileError(f"cannot read XML file: {exc.strerror}", path) from None
    sha = hashlib.sha256(data).hexdigest()
    key = (str(path.resolve()), sha)
    with _cache_lock:
        doc = _cache.get(key)
        if doc is not None:
            _cache.move_to_end(key)
            return doc
    doc = parse_xml_bytes(data, str(path), sha256=sha)
    with _cache_lock:
        _cache[key] = doc
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return doc


def parse_xml_bytes(data: bytes, path: str = "<bytes>", *, sha256: str = "") -> XmlDocument:
    """Parse XML content safely (no memo); ``path`` is used in messages. See :func:`parse_xml`."""
    stack: list[ET.Element] = []
    texts: list[list[str]] = []  # text pieces of the element on top of the stack (before children)
    tails: list[list[str] | None] = []  # tail pieces of the last closed child of each open element
    lines: dict[int, int] = {}
    root: list[ET.Element] = []
    parser = expat.ParserCreate()
    parser.buffer_text = True
    parser.buffer_size = 1 << 16

    def flush_tail(level: int) -> None:
        pieces = tails[level]
        if pieces:
            stack[level][-1].tail = "".join(pieces)
        tails[level] = None

    def start(tag, attrs):
        el = ET.Element(tag, attrs)
        lines[id(el)] = parser.CurrentLineNumber
        if stack:
            level = len(stack) - 1
            flush_tail(level)
            if texts[level] is not None:
                stack[level].text = "".join(texts[level]) if texts[level] else None
                texts[level] = None
            stack[level].append(el)
        else:
            root.append(el)
        stack.append(el)
        texts.append([])
        tails.append(None)

    def end(tag):
        level = len(stack) - 1
        if texts[level] is not None:
            stack[level].text = "".join(texts[level]) if texts[level] else None
        flush_tail(level)
        stack.pop()
        texts.pop()
        tails.pop()
        if stack:
            tails[-1] = []

    def chars(text):
        if not stack:
            return
        level = len(stack) - 1
        if texts[level] is not None:
            texts[level].append(text)
        else:
            if tails[level] is None:
                tails[level] = []
            tails[level].append(text)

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
        raise InputFileError(
            "DTD or entity declaration found; parameters files may not declare entities (refused for safety)",
            path,
            exc.line,
        ) from None
    except expat.ExpatError as exc:
        raise InputFileError(
            f"malformed XML: {expat.ErrorString(exc.code)} at column {exc.offset + 1}", path, exc.lineno
        ) from None
    if not root:
        raise InputFileError("no root element", path)
    return XmlDocument(root[0], str(path), lines, sha256)


class _Refused(Exception):
    def __init__(self, line):
        self.line = line
