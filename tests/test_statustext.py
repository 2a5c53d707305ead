"""groundstation.statustext: chunked STATUSTEXTs (MAVLink 2: a non-zero id, chunk_seq, the
chunk shorter than 50 bytes last) become the texts the vehicle said."""

from __future__ import annotations

from autopilot.message_builders import statustext_message
from groundstation.statustext import TextJoiner
from wire.codec import mavlink


def test_chunks_are_joined_and_short_texts_pass_as_they_are() -> None:
    long_text = "x" * 50 + "y" * 50  # an exact multiple of 50: an empty chunk ends it
    joiner = TextJoiner()
    got = [joiner.add(m) for m in [*statustext_message(4, "short"),
                                   *statustext_message(2, long_text + "z")]]
    assert got[0] == [(4, "short")]
    assert got[1:-1] == [[], []] and got[-1] == [(2, long_text + "z")]
    exact = TextJoiner()
    assert [t for m in statustext_message(6, long_text) for t in exact.add(m)] == [
        (6, long_text)]


def test_a_text_whose_last_chunk_was_lost_is_given_when_another_completes() -> None:
    joiner = TextJoiner()
    first = statustext_message(4, "a" * 60)  # two chunks; the second is lost
    assert joiner.add(first[0]) == []
    other = mavlink.MAVLink_statustext_message(6, b"b" * 10, 999, 0)
    assert joiner.add(other) == [(4, "a" * 50), (6, "b" * 10)]  # each with its own severity
