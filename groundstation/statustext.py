"""The vehicle's STATUSTEXTs as whole texts: MAVLink 2 sends a text longer than 50 characters
in chunks that share a non-zero `id`, numbered by `chunk_seq`; the chunk shorter than 50 (or
holding a NUL) is the last. A text whose chunks do not all arrive is given as far as it came
once a later text with another id completes, so a lost chunk loses nothing else.

Both tables are bounded, whatever the sender sends: at most OPEN_TEXTS_MAX texts waiting for
chunks (the oldest is given as far as it came when another opens), and a history of the last
HISTORY_MAX whole texts (`TextHistory`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator

from wire.codec import MavlinkMessage, decode_char_field

CHUNK_LEN = 50
OPEN_TEXTS_MAX = 16  # texts waiting for chunks; the spec's chunked texts come one at a time
HISTORY_MAX = 1000  # whole texts kept by a connection


class TextJoiner:
    def __init__(self) -> None:
        self._open: dict[int, tuple[int, dict[int, str]]] = {}  # id -> severity, chunks

    def add(self, msg: MavlinkMessage) -> list[tuple[int, str]]:
        """(severity, text) of the texts this STATUSTEXT completes, oldest first."""
        text = decode_char_field(msg.text)
        if not msg.id:
            return [(msg.severity, text)]
        given_up: list[tuple[int, str]] = []
        if msg.id not in self._open and len(self._open) >= OPEN_TEXTS_MAX:
            oldest = next(iter(self._open))
            severity, chunks = self._open.pop(oldest)
            given_up.append((severity, _joined(chunks)))
        _, chunks = self._open.setdefault(msg.id, (msg.severity, {}))
        chunks[msg.chunk_seq] = text
        if len(text) == CHUNK_LEN:
            return given_up
        # the others were given up on (their last chunk was lost), then this one
        ids = [i for i in self._open if i != msg.id] + [msg.id]
        return given_up + [(severity, _joined(chunks))
                           for severity, chunks in map(self._open.pop, ids)]


class TextHistory:
    """The last `bound` whole texts, indexed as if every text ever received were kept: len()
    counts them all, and `history[n:]` is what came after the first n (those still kept), so a
    caller notes len() and later reads what came since."""

    def __init__(self, bound: int = HISTORY_MAX) -> None:
        self._texts: deque[str] = deque(maxlen=bound)
        self._count = 0

    def append(self, text: str) -> None:
        self._texts.append(text)
        self._count += 1

    def __iadd__(self, texts: list[str]) -> TextHistory:
        for text in texts:
            self.append(text)
        return self

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[str]:
        return iter(self._texts)

    def __contains__(self, text: object) -> bool:
        return text in self._texts

    def __getitem__(self, index: slice) -> list[str]:
        """Texts by their number in arrival order (only a slice with step 1; forgotten ones are
        left out)."""
        if not isinstance(index, slice) or index.step not in (None, 1):
            raise TypeError("a TextHistory takes a slice such as [n:]")
        first = self._count - len(self._texts)  # the number of the oldest text kept
        start, stop, _ = index.indices(self._count)
        return list(self._texts)[max(start, first) - first: max(stop, first) - first]


def _joined(chunks: dict[int, str]) -> str:
    return "".join(chunks[k] for k in sorted(chunks))
