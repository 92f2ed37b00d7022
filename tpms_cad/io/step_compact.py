"""Share identical geometric leaves in a STEP file's DATA section.

OCCT's writer gives every pcurve its own 2-D representation context and writes a vertex's
point again as the first and last pole of every curve that ends there: much of a cell's file
is such repeats (docs/brep.md, "The STEP text"). STEP lets one instance be referenced from
many places, so each distinct point, direction and 2-D context is written once and references
to its repeats point at it instead (entity numbers keep their gaps, which the format allows).
Only unnamed entities that reference nothing are shared: topology (vertices, edges) is never
merged, so the shape that a reader builds is the same.
"""

from __future__ import annotations

import re

# A record of a leaf that is a pure value, as OCCT's writer prints it (one record per line
# start; `[^#;]*` keeps the match inside one record that references nothing).
_LEAF_RECORD = re.compile(
    rb"^#(\d+) = ((?:CARTESIAN_POINT\(''|DIRECTION\(''|\( GEOMETRIC_REPRESENTATION_CONTEXT\(2\))"
    rb"[^#;]*);\n", re.M)
# Strings are matched (and kept) so that a '#' inside one is never taken for a reference.
_STRING_OR_REFERENCE = re.compile(rb"('(?:[^']|'')*'|#\d+)")
# The key of a leaf is its text without white space (the writer wraps lines between tokens,
# at places that depend on the record's number); the only string with a space in these
# leaves is the context's '2D SPACE'.
_WHITE_SPACE = re.compile(rb"\s+")


CHUNK_BYTES = 1 << 20  # references rewritten a megabyte at a time: no list of every token in a 300 MB file


def share_identical_leaves(text: bytes) -> bytes:
    """The same file with each distinct point, direction and 2-D context written once."""
    start = text.find(b"\nDATA;\n")
    end = text.rfind(b"ENDSEC;")
    if start < 0 or end <= start:
        return text
    repeat_of, repeats = _repeated_leaves(text, start, end)
    if not repeat_of:
        return text
    out = [text[:start]]
    kept: list[bytes] = []  # the text between repeats, waiting for its references to be rewritten
    size, position = 0, start
    for begin, finish in repeats + [(end, end)]:
        kept.append(text[position:begin])
        size, position = size + begin - position, finish
        if size >= CHUNK_BYTES or begin == end:
            pieces = _STRING_OR_REFERENCE.split(b"".join(kept))  # text, token, text, token, ...
            pieces[1::2] = [repeat_of.get(token, token) for token in pieces[1::2]]
            out.append(b"".join(pieces))
            kept, size = [], 0
    out.append(text[end:])
    return b"".join(out)


def _repeated_leaves(text: bytes, start: int, end: int) -> tuple[dict[bytes, bytes], list[tuple[int, int]]]:
    """`#id` of each repeated leaf -> `#id` of its first instance, and the repeats' spans."""
    first_of: dict[bytes, bytes] = {}  # a leaf's text without white space -> `#id` of its first instance
    repeat_of: dict[bytes, bytes] = {}
    spans = []
    for match in _LEAF_RECORD.finditer(text, start, end):
        body = match.group(2)
        key = _WHITE_SPACE.sub(b"", body) if b"\n" in body else body
        reference = b"#" + match.group(1)
        first = first_of.setdefault(key, reference)
        if first is not reference:
            repeat_of[reference] = first
            spans.append(match.span())
    return repeat_of, spans
