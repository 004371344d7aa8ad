"""Per-publisher sequence numbers: the stamp on the wire and what a receiver counts."""

from __future__ import annotations

from dfcoa_net.net.seqbook import SeqBook, read, stamp


def test_a_stamp_reads_back_and_garbage_is_not_one():
    assert read(stamp(42, True, "agent3-1234")) == (42, True, "agent3-1234")
    assert read(stamp(7, False, "world-9")) == (7, False, "world-9")
    for junk in (b"", b"\x00" * 9, stamp(1, True, "x")[:-1] + b"\xff", b"\x01" * 9 + b"a b",
                 stamp(1, True, "a" * 40)[:9] + b"\x02abc"):
        assert read(junk) is None


def _feed(book: SeqBook, seqs, topic="ugv-1-cmd", pub="agent1-1", reliable=True):
    for s in seqs:
        book.observe(topic, stamp(s, reliable, pub))


def test_in_order_stream_has_nothing_to_count():
    book = SeqBook()
    _feed(book, range(5, 105))  # a receiver that joined late: its first number is the base
    assert book.take() == [("ugv-1-cmd", "agent1-1", True, 100, 0, 0, 0)]
    assert book.take() == []  # nothing new since


def test_gaps_duplicates_and_late_arrivals():
    book = SeqBook()
    _feed(book, [1, 2, 5, 3, 5, 6, 6, 9])
    # skipped 3, 4 (then 3 came late: reordered), 7, 8; 5 and 6 seen twice
    (row,) = book.take()
    assert row == ("ugv-1-cmd", "agent1-1", True, 8, 4, 2, 1)
    received, gaps, dups, reordered = row[3:]
    assert gaps - reordered == 3  # 4, 7 and 8 are lost


def test_a_restarted_publisher_is_a_new_stream_not_a_jump_back():
    book = SeqBook()
    _feed(book, range(1, 50), pub="agent2-100")
    _feed(book, range(1, 10), pub="agent2-200")  # the same agent after a restart
    rows = {r[1]: r for r in book.take()}
    assert rows["agent2-100"][4:] == (0, 0, 0)
    assert rows["agent2-200"][3:] == (9, 0, 0, 0)


def test_unstamped_messages_are_counted_apart():
    book = SeqBook()
    book.observe("world-clock", None)
    book.observe("world-clock", b"nonsense")
    assert book.unstamped == 2 and book.take() == []


def test_take_gives_deltas_per_interval():
    book = SeqBook()
    _feed(book, [1, 2, 4])
    first = book.take()[0][3:]
    assert first == (3, 1, 0, 0)
    _feed(book, [5, 6, 8])
    second = book.take()[0][3:]
    assert second == (3, 1, 0, 0)
    # the intervals add up to everything counted: 6 received, 2 gaps
    assert tuple(a + b for a, b in zip(first, second, strict=True)) == (6, 2, 0, 0)
