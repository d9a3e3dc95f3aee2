"""Text files as rendergraph reads them: UTF-8, and when not, a message that says what they are.

Graph and scene files, and the text mesh formats (OBJ, MTL, OFF, ASCII PLY and STL, glTF), are
UTF-8.  A file saved as UTF-16 (Windows Notepad's "Unicode"), a binary file with a text suffix,
or Latin-1 text would otherwise fail deep inside a parser with a message about a codec or a
missing module; :func:`decode_text` names the encoding or the first offending byte, with its
line, and the fix.  A UTF-8 byte-order mark is dropped (Windows editors write one; the text is
still UTF-8).
"""

from __future__ import annotations

from .errors import RenderGraphError

__all__ = ["BOMS", "UTF8_BOM", "decode_text"]

UTF8_BOM = b"\xef\xbb\xbf"
#: Byte-order marks of encodings that are not UTF-8 (UTF-32 first: its LE mark starts like UTF-16's).
BOMS = ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"), (b"\xff\xfe", "UTF-16"),
        (b"\xfe\xff", "UTF-16"))
# Bytes no text file holds: C0 controls other than tab, newline, vertical tab, form feed, return.
# Found with bytes.translate + find (memory speed) rather than a regex scan (about 9 ns a byte).
_BINARY_BYTES = bytes(range(0x00, 0x09)) + bytes(range(0x0E, 0x20))
_MARK = bytes(0 if b in _BINARY_BYTES else 1 for b in range(256))  # translate table: those bytes -> 0
_REENCODE = "re-save it as UTF-8 (any text editor can)"


def _first_binary(data: bytes) -> int:
    """The offset of the first byte no text holds, or -1."""
    return data.translate(_MARK).find(0)


def _utf16_without_bom(sample: bytes) -> bool:
    """ASCII text stored as UTF-16 without a byte-order mark: every other byte is zero."""
    if len(sample) < 16:
        return False
    even, odd = sample[0::2], sample[1::2]
    zeros_even, zeros_odd = even.count(0) / len(even), odd.count(0) / len(odd)
    return (zeros_odd > 0.9 and zeros_even < 0.1) or (zeros_even > 0.9 and zeros_odd < 0.1)


def decode_text(data: bytes, kind: str, source: str | None, error: type[RenderGraphError], *,
                suffix: str = "", offset: int = 0) -> str:
    """``data`` decoded as UTF-8 (a UTF-8 byte-order mark dropped), or ``error`` saying why not.

    Args:
        data: the file's bytes (or part of them).
        kind: what the file is, for messages (``"OBJ"``, ``"graph"``).
        source: the file, for messages.
        error: the exception class to raise (``SceneError``, ``GraphError``...).
        suffix: the file's suffix without the dot, for the hint.
        offset: where ``data`` starts in the file, so byte positions count from its start.

    Raises:
        error: UTF-16 or UTF-32 text (with or without a byte-order mark), binary data (the
            offset, byte and line of the first control byte), or bytes that are not UTF-8.
    """
    for bom, encoding in BOMS:
        if data.startswith(bom):
            raise error(f"{encoding} text (it starts with a {encoding} byte-order mark); {kind} files are read as "
                        "UTF-8", file=source, hint=_REENCODE)
    if data.startswith(UTF8_BOM):
        data, offset = data[len(UTF8_BOM):], offset + len(UTF8_BOM)
    pos = _first_binary(data)
    if pos >= 0:
        if _utf16_without_bom(data[:4096]):
            raise error(f"UTF-16 text (every other byte is zero); {kind} files are read as UTF-8", file=source,
                        hint=_REENCODE)
        line = data.count(b"\n", 0, pos) + 1
        raise error(f"not a text {kind} file: binary data at byte {offset + pos} (0x{data[pos]:02x}, line {line})",
                    file=source, hint=f"check that it really is a {'.' + suffix if suffix else kind} file; re-export "
                                      "it")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise error(f"not UTF-8 text: byte 0x{data[exc.start]:02x} at byte {offset + exc.start} (line {line}) is not "
                    "valid UTF-8 (Latin-1 or Windows-1252 text?)", file=source, hint="re-save it as UTF-8") from None
