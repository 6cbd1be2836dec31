"""STATUSTEXT: a whole text in 50-byte chunks, as the MAVLink spec chunks it (id and chunk_seq)."""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

CHUNK = 50


def statustext(severity: int, text: str, text_id: int) -> list:
    """The STATUSTEXT messages of ``text``; ``text_id`` (1..65535) ties the chunks of one long text."""
    data = text.encode("utf-8", "replace")
    if len(data) <= CHUNK:
        return [mavlink.MAVLink_statustext_message(severity, data, 0, 0)]
    chunks = [data[i:i + CHUNK] for i in range(0, len(data), CHUNK)]
    if len(chunks[-1]) == CHUNK:
        chunks.append(b"")  # the end of a text is a chunk shorter than 50 bytes
    return [mavlink.MAVLink_statustext_message(severity, c, text_id, k) for k, c in enumerate(chunks)]
