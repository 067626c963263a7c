"""The bag writer's bound writers of topics whose layout is learnt (a part of
:class:`~flexgripper.recording.bag.BagWriter`): one message, a sample's rows at one time, a
block of rows in arrival order -- each what :meth:`BagWriter.write` of its messages in turn
does (the same chunks, counts and metadata.yaml), with the lookups and checks done once."""

from __future__ import annotations

from array import array

import numpy as np

from ..errors import InputError
from .mcapstream import McapStream

__all__ = ["FastWrites"]


class FastWrites:
    """The bound writers; the bag's state (topics, counts, times, stream) is BagWriter's."""

    def writer(self, topic: str):
        """``write(msg, log_time_ns, publish_time_ns) -> bool`` for a topic whose layout is
        learnt (None before): what :meth:`write` does for a message of that shape, with the
        lookups done once; False, and nothing written, for anything else."""
        fast = self._fast.get(topic)
        if fast is None:
            return None
        cls, channel, layout = fast
        fits, fill = layout.fits, layout.filler()
        add, counts = self._mcap.add_filled, self._counts

        def write(msg, log_t, pub_t) -> bool:
            if type(msg) is not cls or self._closed or type(log_t) is not int or \
                    type(pub_t) is not int or not (0 <= log_t < 2**63 and 0 <= pub_t < 2**63) \
                    or not fits(msg):
                return False
            chunk_written = add(channel, layout, fill, msg, log_t, pub_t)
            counts[topic] += 1
            if self._start_ns is None or log_t < self._start_ns:
                self._note(topic, log_t, chunk_written, counted=True)
                return True
            if log_t > self._end_ns:          # time goes on: the end moves, the start stays
                self._end_ns = log_t
            if chunk_written:
                self._committed_now()
            return True
        return write

    def rows_writer(self, topics):
        """``write(rows, log_time_ns, publish_time_ns)`` of messages on ``topics`` at one
        time, in that order, each given as its numeric fields in :meth:`Layout.values`
        order (the strings are the learnt shape's): the in-process run's path, whose samples
        are numbers before they are messages. Each is written as :meth:`write` writes its
        message, so the chunks and ``metadata.yaml`` are the same. None while a topic's
        layout is not learnt. A closed bag raises; so does a row that is not numbers of its
        layout's length (InputError naming its topic), before anything is written."""
        fast = [self._fast.get(t) for t in topics]
        if None in fast:
            return None
        entries = [(t, channel, layout, len(layout.leaves)) for t, (_, channel, layout)
                   in zip(topics, fast)]
        add, note, mcap = self._mcap.add_filled, self._note, self._mcap
        pairs = [(channel, layout) for _, channel, layout, _ in entries]
        names, sizes = [t for t, *_ in entries], tuple(k for *_, k in entries)
        codes = ["d"] * len(entries)
        size, counts = mcap.rows_size(layout for _, layout in pairs), self._counts

        def one_by_one(rows, log_t: int, pub_t: int) -> None:
            self._check_open()
            rows = [_row(r, topic, k) for r, (topic, _, _, k) in _pairs(rows, entries)]
            log_t, pub_t = self._times(log_t, pub_t)
            for values, (topic, channel, layout, _) in zip(rows, entries):
                note(topic, log_t, add(channel, layout, array.extend, values, log_t, pub_t))

        def write(rows, log_t: int, pub_t: int) -> None:
            # the usual sample: rows of the right lengths, times in order, a chunk that does
            # not end among them -- all at once; anything else message by message
            if self._closed or type(log_t) is not int or type(pub_t) is not int or \
                    not (0 <= pub_t < 2**63) or self._start_ns is None or \
                    not self._start_ns <= log_t < 2**63 or not sizes or \
                    type(rows) not in (list, tuple) or not set(map(type, rows)) <= _ARRAY or \
                    [r.typecode for r in rows] != codes or tuple(map(len, rows)) != sizes or \
                    not mcap.add_rows(pairs, rows, size, log_t, pub_t):
                return one_by_one(rows, log_t, pub_t)
            for topic in names:
                counts[topic] += 1
            if log_t > self._end_ns:
                self._end_ns = log_t
        return write

    def block_writer(self, topics):
        """``write(kinds, log, rows)``: messages on ``topics`` in arrival order -- message i
        on ``topics[kinds[i]]``, logged and published at ``log[i]`` [ns] -- with ``rows[e]``
        (n_e, values) the numeric fields of topic e's messages in turn (:meth:`Layout.values`
        order; the strings are the learnt shape's). What :meth:`write` of each message in
        turn does -- the same chunks, counts and metadata.yaml -- in a few numpy passes (a
        stretch of the in-process run's samples). None while a topic's layout is not
        learnt. A closed bag, times that go back or rows that are not their topics' count
        and length raise InputError before anything is written."""
        fast = [self._fast.get(t) for t in topics]
        if None in fast:
            return None
        entries = [(channel, layout) for _, channel, layout in fast]
        shapes = [len(layout.leaves) for _, layout in entries]
        sizes, mcap = McapStream._sizes(entries), self._mcap

        def write(kinds, log, rows) -> None:
            kinds, log, rows = self._block(topics, shapes, kinds, log, rows)
            if not kinds.size:
                return
            if self._start_ns is None or int(log[0]) < self._start_ns:
                return self._block_one_by_one(topics, entries, kinds, log, rows)
            cum, at, used = np.cumsum(sizes[kinds]), 0, np.zeros(len(topics), dtype=np.int64)
            while at < kinds.size:      # up to the message that fills the chunk, and on
                base = int(cum[at - 1]) if at else 0
                stop = min(kinds.size, at + 1 + int(np.searchsorted(cum[at:] - base,
                                                                    mcap.room())))
                part = kinds[at:stop]
                got = np.bincount(part, minlength=len(topics))
                ended = mcap.add_block(entries, part, log[at:stop],
                                       [r[u:u + g] for r, u, g in zip(rows, used, got)])
                used += got
                for topic, g in zip(topics, got.tolist()):
                    self._counts[topic] += g
                self._end_ns = max(self._end_ns, int(log[stop - 1]))
                if ended:
                    self._committed_now()
                at = stop
        return write

    def _block(self, topics, shapes, kinds, log, rows):
        """A block's arrays, checked (see :meth:`block_writer`)."""
        self._check_open()
        kinds = np.asarray(kinds, dtype=np.intp).reshape(-1)
        log = np.asarray(log).reshape(-1)
        if log.shape != kinds.shape or not (np.issubdtype(log.dtype, np.integer) or
                                            not log.size):
            raise InputError(f"a block of {kinds.size} message(s) needs as many integer "
                             f"log times [ns], got {log.size} of {log.dtype}")
        log = log.astype(np.int64)
        if kinds.size and (kinds.min() < 0 or kinds.max() >= len(topics)):
            raise InputError(f"message kinds must index the {len(topics)} topic(s)")
        if kinds.size and (log[0] < 0 or np.any(np.diff(log) < 0)):
            raise InputError("log times of a block must be >= 0 and never go back")
        counts = np.bincount(kinds, minlength=len(topics))
        if len(rows) != len(topics):
            raise InputError(f"{len(rows)} row block(s) for {len(topics)} topic(s)")
        out = []
        for topic, width, n, r in zip(topics, shapes, counts.tolist(), rows):
            r = np.asarray(r, dtype=np.float64)
            if r.shape != (n, width) and not (n == 0 and r.size == 0):
                raise InputError(f"rows of shape {r.shape}; {n} message(s) of {width} "
                                 f"value(s) expected", where=f"topic {topic!r}")
            out.append(r.reshape(n, width))
        return kinds, log, out

    def _block_one_by_one(self, topics, entries, kinds, log, rows) -> None:
        """A block message by message (the bag's first messages: its start is noted)."""
        used = [0] * len(topics)
        for e, t in zip(kinds.tolist(), log.tolist()):
            channel, layout = entries[e]
            values = array("d", rows[e][used[e]].tobytes())
            used[e] += 1
            self._note(topics[e], t, self._mcap.add_filled(channel, layout, array.extend,
                                                           values, t, t))


_ARRAY = {array}                     # a row's type on the fast path (array('d'))


def _pairs(rows, entries):
    """The rows with their topics' entries (one row per topic, or InputError)."""
    if len(rows) != len(entries):
        raise InputError(f"{len(rows)} row(s) for {len(entries)} topic(s) "
                         f"({', '.join(e[0] for e in entries)})")
    return zip(rows, entries)


def _row(values, topic: str, size: int) -> array:
    """``values`` as the array('d') a layout's row is, checked: ``size`` numbers."""
    try:
        row = values if type(values) is array and values.typecode == "d" else \
            array("d", values)
    except TypeError:
        raise InputError("a row of numbers is expected", where=f"topic {topic!r}") from None
    if len(row) != size:
        raise InputError(f"a row of {len(row)} value(s); its layout has {size}",
                         where=f"topic {topic!r}")
    return row
