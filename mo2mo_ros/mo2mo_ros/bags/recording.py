"""BagRecording: a BagWriter on its own thread, fed through a queue (the recorder's writer)."""
from __future__ import annotations

import collections
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from mo2mo_ros.bags.definitions import message_definition
from mo2mo_ros.bags.writer import BagWriter


@dataclass
class RecordingSummary:
    bag_path: Path
    received: dict[str, int]   # handed to put()
    written: dict[str, int]    # in the bag
    dropped: dict[str, int]    # refused by a full queue or lost to a write error
    error: str = ''            # the writer's failure, if it failed

    @property
    def messages_received(self) -> int:
        return sum(self.received.values())

    @property
    def messages_written(self) -> int:
        return sum(self.written.values())

    @property
    def messages_dropped(self) -> int:
        return sum(self.dropped.values())

    def describe(self) -> str:
        topics = '; '.join(f'{t}: {self.written.get(t, 0)}/{n}'
                           + (f' ({self.dropped[t]} dropped)' if self.dropped.get(t) else '')
                           for t, n in sorted(self.received.items()))
        text = (f'{self.messages_written} of {self.messages_received} messages written to '
                f'{self.bag_path}' + (f' [{topics}]' if topics else ''))
        if self.messages_dropped:
            text += f'; DROPPED {self.messages_dropped}'
        if self.error:
            text += (f'; writer failed: {self.error} (what reached the bag is kept: once the '
                     f'disk has room, run: bag_recover {self.bag_path})')
        return text


class BagRecording:
    """A BagWriter on its own thread, fed through a queue: put() never waits for the disk.

    put() is called from one producer thread (the recorder's DDS take loop); add_topic() may come
    from another: both only append to a deque (atomic under the GIL), and a topic added before
    its first message is written before it, since the writer thread keeps the order.
    Every flush_period_s the chunk in progress goes to the file, so a SIGKILL loses at most
    about that much (plus what waits in the queue).
    """

    def __init__(self, bag_path, *, flush_period_s: float = 0.5, max_queue: int = 1_000_000,
                 **writer_kwargs):
        self.writer = BagWriter(bag_path, **writer_kwargs)  # refusals raise in the caller
        self.path = self.writer.path
        self.flush_period_s = float(flush_period_s)
        self.max_queue = int(max_queue)
        self.received: dict[str, int] = {}
        self.dropped: dict[str, int] = {}
        self._queue: collections.deque = collections.deque()
        self._closing = False
        self._error = ''
        self._summary: RecordingSummary | None = None
        self._thread = threading.Thread(target=self._run, name=f'bag-writer {self.path.name}',
                                        daemon=True)
        self._thread.start()

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: list | None = None,
                  type_hash: str | None = None) -> None:
        message_definition(type_name)  # an unknown type fails here, in the caller's thread
        self.received.setdefault(name, 0)
        self._queue.append((None, (name, type_name, offered_qos_profiles, type_hash)))

    def put(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int,
            sequence: int = 0) -> bool:
        """Queue one message; False (and counted as dropped) if the queue is full or the writer
        has failed."""
        self.received[topic] = self.received.get(topic, 0) + 1
        if len(self._queue) >= self.max_queue or self._error or self._closing:
            self.dropped[topic] = self.dropped.get(topic, 0) + 1
            return False
        self._queue.append((topic, data, log_time_ns, publish_time_ns, sequence))
        return True

    @property
    def queued(self) -> int:
        return len(self._queue)

    @property
    def error(self) -> str:
        """The writer's failure ('' while it works)."""
        return self._error

    @property
    def written(self) -> dict[str, int]:
        return self.writer.message_counts

    def _run(self) -> None:
        queue, writer = self._queue, self.writer
        next_flush = time.monotonic() + self.flush_period_s
        while True:
            try:
                item = queue.popleft()
            except IndexError:
                if self._closing:
                    break
                time.sleep(0.002)  # polling: an Event per message would cost the producer
                item = None
            if item is not None:
                try:
                    if item[0] is None:
                        writer.add_topic(*item[1])
                    else:
                        writer.write(*item)
                except Exception as err:  # noqa: BLE001 - disk full, I/O error: stop, report
                    self._error = f'{type(err).__name__}: {err}'
                    self._count_lost(item)
                    while queue:
                        self._count_lost(queue.popleft())
                    break
            now = time.monotonic()
            if now >= next_flush:
                try:
                    writer.flush()
                except Exception as err:  # noqa: BLE001
                    self._error = f'{type(err).__name__}: {err}'
                    break
                next_flush = now + self.flush_period_s

    def _count_lost(self, item) -> None:
        if item[0] is not None:
            self.dropped[item[0]] = self.dropped.get(item[0], 0) + 1

    def close(self) -> RecordingSummary:
        """Write what is queued, close the bag (idempotent); the counts."""
        if self._summary is None:
            self._closing = True
            self._thread.join()
            try:
                self.writer.close()
            except Exception as err:  # noqa: BLE001
                self._error = self._error or f'{type(err).__name__}: {err}'
            self._summary = RecordingSummary(self.path, dict(self.received),
                                             self.writer.message_counts, dict(self.dropped),
                                             self._error)
        return self._summary
