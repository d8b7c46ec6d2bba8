"""The live capture's count of messages lost on the way, from the writers' sequence numbers."""
from __future__ import annotations

from geo_dmp_ros.nodes.demo_capture import _Streams


def _seen(streams: _Streams, topic: str, seqs: list) -> None:
    for seq in seqs:
        streams.count_lost(topic, {"publication_sequence_number": seq})


def test_gaps_in_a_writers_sequence_count_as_lost_messages() -> None:
    s = _Streams()
    _seen(s, "w", [1, 2, 3, 7, 8, 10])
    assert s.lost == {"w": 4}


def test_a_new_writer_and_a_middleware_without_sequence_numbers_lose_nothing() -> None:
    s = _Streams()
    _seen(s, "w", [1, 2, 3, 1, 2])  # a second player starts at 1 again
    _seen(s, "p", [None, None, 0])
    assert s.lost == {}
    _seen(s, "w", [5])  # after the second writer's 2
    assert s.lost == {"w": 2}
