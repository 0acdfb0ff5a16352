"""A WebSocket server's front door that accepts an older name of its subprotocol.

foxglove-sdk's server (0.30) accepts only the subprotocols foxglove.sdk.v1 and foxglove.sdk.v1.1;
a client that offers only the older name of the same protocol, foxglove.websocket.v1 (Lichtblick
before its 2025-12 release, foxglove_bridge 0.8-era clients, roslibjs-foxglove), gets HTTP 400
"Missing expected sec-websocket-protocol header", and the SDK has no setting for it. The
Foxglove maintainers state that foxglove.sdk.v1 is foxglove.websocket.v1 renamed, the same ops
and binary frames (foxglove/ros-foxglove-bridge#382, lichtblick-suite/lichtblick#819).

SubprotocolFront listens where the server should, reads each connection's upgrade request and:
  - offered a protocol the server speaks: passes the request on as it is;
  - offered only an alias (foxglove.websocket.v1): passes it on naming the server's protocol,
    and names the alias in the server's 101 answer, as the client requires;
  - offered none the server or an alias speaks: answers 400 itself, the reason in the body
    (which protocols it speaks, which the client offered), and closes;
and then copies bytes both ways unchanged. The server behind it listens on 127.0.0.1 only.
"""
from __future__ import annotations

import re
import socket
import threading
from typing import Callable

#: [B] the longest upgrade request taken (a browser's is under 2 KiB)
MAX_REQUEST = 64 * 1024
#: [s] a client that has not sent its whole upgrade request by then is dropped
REQUEST_TIMEOUT_S = 10.0
_PROTOCOL_HEADER = re.compile(rb'^sec-websocket-protocol:[ \t]*(.*?)[ \t]*$', re.I | re.M)


def offered_protocols(head: bytes) -> list[str]:
    """The subprotocols an HTTP request head offers (every Sec-WebSocket-Protocol header)."""
    return [p.strip() for value in _PROTOCOL_HEADER.findall(head)
            for p in value.decode('latin-1').split(',') if p.strip()]


def is_upgrade(head: bytes) -> bool:
    return re.search(rb'^upgrade:[ \t]*websocket', head, re.I | re.M) is not None


def set_protocol(head: bytes, protocol: str) -> bytes:
    """head with its Sec-WebSocket-Protocol header(s) replaced by one naming protocol."""
    lines = [line for line in head.split(b'\r\n') if not _PROTOCOL_HEADER.match(line)]
    return b'\r\n'.join(lines[:1] + [b'Sec-WebSocket-Protocol: ' + protocol.encode()] + lines[1:])


def refusal(reason: str) -> bytes:
    body = (reason + '\n').encode()
    return (b'HTTP/1.1 400 Bad Request\r\nContent-Type: text/plain; charset=utf-8\r\n'
            b'Connection: close\r\nContent-Length: ' + str(len(body)).encode() + b'\r\n\r\n'
            + body)


def choose(offered: list[str], speaks: tuple[str, ...], aliases: dict[str, str]):
    """(what to ask the server for, what to name in the answer) or None when nothing fits:
    the first offered protocol it speaks (asked as offered: no renaming), else the first
    offered alias (asked as its protocol, answered as the alias)."""
    for protocol in offered:
        if protocol in speaks:
            return None, None                      # pass the request on as it is
    for protocol in offered:
        if protocol in aliases:
            return aliases[protocol], protocol
    return None


class SubprotocolFront:
    """Listens on host:port (port 0: any free one, then .port) and serves each connection
    through the server on 127.0.0.1:backend_port, as the module says. close() ends it and every
    connection it holds. log(text) is told of each refusal."""

    def __init__(self, host: str, port: int, backend_port: int, speaks: tuple[str, ...],
                 aliases: dict[str, str], log: Callable[[str], None] = lambda text: None):
        self.backend_port, self.speaks, self.aliases, self.log = backend_port, speaks, aliases, log
        family = socket.AF_INET6 if ':' in host else socket.AF_INET
        self._listener = socket.socket(family, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._listener.bind((host, port))
            self._listener.listen(16)
        except OSError:
            self._listener.close()
            raise
        self.port = self._listener.getsockname()[1]
        self._lock = threading.Lock()
        self._open: set[socket.socket] = set()
        self._closed = False
        self.renamed = 0                     # connections served under an alias
        self.refused = 0
        self._thread = threading.Thread(target=self._accept, name='ws_front', daemon=True)
        self._thread.start()

    def close(self) -> None:
        with self._lock:
            self._closed = True
            sockets, self._open = list(self._open), set()
        try:
            self._listener.shutdown(socket.SHUT_RDWR)   # wakes accept()
        except OSError:
            pass
        self._listener.close()
        for sock in sockets:
            _close(sock)
        self._thread.join(timeout=5.0)

    def _keep(self, *sockets) -> bool:
        with self._lock:
            if self._closed:
                return False
            self._open.update(sockets)
            return True

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._listener.accept()
            except OSError:
                return                                  # closed
            if not self._keep(client):
                _close(client)
                return
            threading.Thread(target=self._serve, args=(client,), name='ws_front_conn',
                             daemon=True).start()

    def _serve(self, client: socket.socket) -> None:
        backend = None
        try:
            head, rest = _read_head(client, MAX_REQUEST, REQUEST_TIMEOUT_S)
            if head is None:
                return
            answer_as = None
            if is_upgrade(head):
                offered = offered_protocols(head)
                chosen = choose(offered, self.speaks, self.aliases)
                if chosen is None:
                    reason = (f'this Foxglove WebSocket server speaks the subprotocols '
                              f'{", ".join(self.speaks + tuple(self.aliases))}; the client '
                              f'offered {", ".join(offered) if offered else "none"} '
                              '(Sec-WebSocket-Protocol)')
                    self.refused += 1
                    self.log(f'refused a client: {reason}')
                    client.sendall(refusal(reason))
                    return
                ask, answer_as = chosen
                if ask is not None:
                    head = set_protocol(head, ask)
            backend = socket.create_connection(('127.0.0.1', self.backend_port), timeout=10.0)
            if not self._keep(backend):
                return
            backend.sendall(head + b'\r\n\r\n' + rest)
            if answer_as is not None:
                reply, more = _read_head(backend, MAX_REQUEST, REQUEST_TIMEOUT_S)
                if reply is None:
                    return
                if reply.split(b' ', 2)[1:2] == [b'101']:
                    reply = set_protocol(reply, answer_as)
                    self.renamed += 1
                client.sendall(reply + b'\r\n\r\n' + more)
            client.settimeout(None)
            backend.settimeout(None)
            other = threading.Thread(target=_copy, args=(backend, client), daemon=True,
                                     name='ws_front_down')
            other.start()
            _copy(client, backend)
            other.join()
        except OSError:
            pass
        finally:
            with self._lock:
                self._open.discard(client)
                self._open.discard(backend)
            _close(client)
            if backend is not None:
                _close(backend)


def _read_head(sock: socket.socket, limit: int, timeout: float):
    """(the HTTP head without its blank line, the bytes after it) or (None, b'') when the peer
    closed, took too long or sent more than limit before the blank line."""
    sock.settimeout(timeout)
    data = b''
    while b'\r\n\r\n' not in data:
        if len(data) > limit:
            return None, b''
        try:
            chunk = sock.recv(4096)
        except (socket.timeout, OSError):
            return None, b''
        if not chunk:
            return None, b''
        data += chunk
    head, rest = data.split(b'\r\n\r\n', 1)
    return head, rest


def _copy(source: socket.socket, sink: socket.socket) -> None:
    """source's bytes to sink until source ends; then sink's sending side is shut."""
    try:
        while chunk := source.recv(1 << 16):
            sink.sendall(chunk)
    except OSError:
        pass
    try:
        sink.shutdown(socket.SHUT_WR)
    except OSError:
        pass


def _close(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    sock.close()
