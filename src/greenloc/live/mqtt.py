"""The paho-mqtt glue: broker addresses, credentials, TLS, and a connection that comes back.

:class:`Link` wraps one paho client. After the first connection paho's network thread
keeps it up: it connects again by itself when the broker goes away
(``reconnect_delay_set``, its loop's automatic reconnect). The link adds what paho
does not do: it subscribes again after every connection, hands each message and each
(re)connection to the caller's thread (one thread takes them, moves the clock and
publishes: they never race), acknowledges a message once the caller has taken it
(journaled), says in the log when the broker goes and comes back, and refuses to
start when the broker cannot be reached or rejects the credentials.
"""

from __future__ import annotations

import ipaddress
import logging
import os
import queue
import re
import socket
import ssl
import stat
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import paho.mqtt.client as paho
from paho.mqtt.enums import CallbackAPIVersion, MQTTProtocolVersion

from greenloc.errors import GreenlocError

DEFAULT_PORTS = {"mqtt": 1883, "mqtts": 8883}
RECONNECT_DELAY_S = 1
"""paho's wait between two tries to reach a broker that went away (its first and its
longest, ``reconnect_delay_set``): back within a second or so of its return."""
CONNECT_TIMEOUT_S = 10.0
"""How long the first connection may take (TCP, TLS and the broker's answer)."""
UNREACHABLE_LOG_S = 60.0
"""While the broker stays away, a line at most this often (the tries go on meanwhile)."""
KEEPALIVE_S = 30
SHORT_CONNECTION_S = 1.0
SHORT_CONNECTIONS_HINT = 3
"""A connection the broker closes within :data:`SHORT_CONNECTION_S` of accepting it, this
many times in a row, is said once with its likely cause."""
MAX_HANDED = 100
"""Most messages handed to the caller per :meth:`Link.loop` (its clock and its play work
get their turn between two batches)."""

_log = logging.getLogger(__name__)
_QUIET = logging.getLogger(f"{__name__}.quiet")
"""A logger whose records go nowhere (a probe's connection says nothing)."""
_QUIET.addHandler(logging.NullHandler())
_QUIET.propagate = False


@dataclass(frozen=True)
class Broker:
    """Where the broker is: ``mqtt://host:port`` or ``mqtts://host:port`` (TLS)."""

    host: str
    port: int
    tls: bool

    def __str__(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{'mqtts' if self.tls else 'mqtt'}://{host}:{self.port}"


_HOST = re.compile(r"[A-Za-z0-9]([A-Za-z0-9._-]*[A-Za-z0-9])?")
_NETLOC = re.compile(r"(?:\[(?P<v6>[^\]]*)\]|(?P<host>[^:\[\]]*))(?::(?P<port>[0-9]*))?")


def parse_broker(url: str) -> Broker:
    """Read ``mqtt://HOST[:PORT]`` or ``mqtts://HOST[:PORT]`` (HOST a name, an IPv4
    address or an IPv6 one in brackets); anything else is one :class:`GreenlocError`."""
    how = "write mqtt://HOST:PORT or mqtts://HOST:PORT (TLS)"
    if not isinstance(url, str) or any(ord(ch) < 33 or ord(ch) == 127 for ch in url):
        raise GreenlocError(f"--broker {url!r}: a space or a control character; {how}")
    try:
        parts = urlsplit(url)
    except ValueError as exc:
        raise GreenlocError(f"--broker {url!r}: {exc}; {how}") from None
    if parts.scheme not in DEFAULT_PORTS or not parts.netloc:
        raise GreenlocError(f"--broker {url!r}: {how}")
    if "@" in parts.netloc:
        raise GreenlocError("--broker must not hold credentials: pass --username and "
                            "--password-file (a password on the command line is visible to "
                            "every user of the machine)")
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise GreenlocError(f"--broker {url!r}: only a scheme, a host and a port")
    match = _NETLOC.fullmatch(parts.netloc)
    if match is None:
        raise GreenlocError(f"--broker {url!r}: not a host and a port; {how}")
    if match["v6"] is not None:
        try:
            host = str(ipaddress.IPv6Address(match["v6"]))
        except ValueError:
            raise GreenlocError(f"--broker {url!r}: [{match['v6']}] is not an IPv6 "
                                "address") from None
    else:
        host = match["host"]
        if not _HOST.fullmatch(host):
            raise GreenlocError(f"--broker {url!r}: {host!r} is not a host name or an "
                                f"address; {how}")
    port = DEFAULT_PORTS[parts.scheme] if match["port"] is None else \
        int(match["port"]) if match["port"].isdigit() else -1
    if not 1 <= port <= 65535:
        raise GreenlocError(f"--broker {url!r}: the port is not a number in 1-65535")
    return Broker(host, port, parts.scheme == "mqtts")


@dataclass(frozen=True)
class Credentials:
    """A user name and its password (None, None: an anonymous client)."""

    username: str | None = None
    password: str | None = None

    def __repr__(self) -> str:  # never print the password
        return f"Credentials(username={self.username!r})"


def read_credentials(username: str | None, password_file: str | os.PathLike[str] | None,
                     insecure: bool) -> Credentials:
    """The credentials to connect with; refuses to go without any unless ``insecure``.

    The password is read from a file (its first line), never from the command line.
    """
    if insecure:
        if username is not None or password_file is not None:
            raise GreenlocError("--insecure connects without credentials: drop --username and "
                                "--password-file, or drop --insecure")
        return Credentials()
    if username is None or password_file is None:
        raise GreenlocError("refusing to connect without credentials: pass --username and "
                            "--password-file (a file holding the password), or --insecure "
                            "for a broker that takes anonymous clients")
    path = Path(password_file)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise GreenlocError(f"--password-file {path}: cannot read it ({exc})") from None
    lines = text.splitlines()
    password = lines[0] if lines else ""
    if not password:
        raise GreenlocError(f"--password-file {path}: empty; write the password on its "
                            "first line")
    return Credentials(username, password)


def password_file_warning(path: str | os.PathLike[str] | None) -> str | None:
    """A warning when users other than the file's owner may read the password file."""
    if path is None:
        return None
    try:
        mode = Path(path).stat().st_mode
    except OSError:
        return None
    if not mode & (stat.S_IRGRP | stat.S_IROTH):
        return None
    who = " and ".join(w for w, bit in (("its group", stat.S_IRGRP), ("every user",
                                                                      stat.S_IROTH))
                       if mode & bit)
    return (f"--password-file {path} may be read by {who} (mode {stat.S_IMODE(mode):o}); "
            f"chmod 600 {path}")


def make_client(client_id: str, credentials: Credentials, broker: Broker,
                ca_file: str | os.PathLike[str] | None, *, clean_session: bool) -> paho.Client:
    """A paho client (MQTT 3.1.1) with the credentials and, for ``mqtts``, TLS."""
    client = paho.Client(CallbackAPIVersion.VERSION2, client_id=client_id,
                         clean_session=clean_session, protocol=MQTTProtocolVersion.MQTTv311)
    if credentials.username is not None:
        client.username_pw_set(credentials.username, credentials.password)
    if broker.tls:
        if ca_file is not None and not Path(ca_file).is_file():
            raise GreenlocError(f"--ca-file {ca_file}: file not found")
        try:
            client.tls_set(ca_certs=None if ca_file is None else str(ca_file),
                           cert_reqs=ssl.CERT_REQUIRED)
        except (ssl.SSLError, OSError, ValueError) as exc:
            raise GreenlocError(f"TLS set-up failed ({exc}); check --ca-file") from None
    elif ca_file is not None:
        raise GreenlocError("--ca-file needs a TLS broker: write mqtts://HOST:PORT")
    client.max_inflight_messages_set(1000)
    return client


def connect_error(broker: Broker, exc: BaseException) -> str:
    """One line for a first connection that failed with ``exc``."""
    if isinstance(exc, ssl.SSLCertVerificationError):
        return (f"TLS: the certificate of the broker {broker} is not trusted "
                f"({exc.verify_message}); check --ca-file and the host name in --broker")
    if isinstance(exc, ssl.SSLError):
        return f"TLS with the broker {broker} failed ({exc.reason or exc}); check --ca-file"
    if isinstance(exc, socket.gaierror):
        return f"cannot reach the broker {broker}: unknown host ({exc.strerror})"
    if isinstance(exc, TimeoutError | socket.timeout):
        return f"cannot reach the broker {broker}: no answer (timed out); is it running?"
    reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
    return f"cannot reach the broker {broker} ({reason}); is it running?"


def probe(broker: Broker, credentials: Credentials, ca_file: str | os.PathLike[str] | None,
          timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Check that the broker can be reached and takes the credentials (and, for
    ``mqtts``, that TLS holds), with a throwaway clean session; one
    :class:`GreenlocError` if not. Nothing is logged."""
    client = make_client(f"greenloc-probe-{os.getpid()}-{time.monotonic_ns() % 10**9}",
                         credentials, broker, ca_file, clean_session=True)
    link = Link(client, broker, (), on_message=lambda *_: None, on_connect=lambda: None,
                quiet=True)
    try:
        link.start(timeout_s)
    finally:
        link.stop()


class Link:
    """One connection to the broker, kept up by paho's network thread.

    Parameters
    ----------
    client : paho.Client
        From :func:`make_client`.
    broker : Broker
        Where to connect.
    subscriptions : sequence of str
        Topic filters subscribed (QoS 1) after every connection.
    on_message : callable
        ``(topic, payload, dup)`` for every message, in the caller's thread
        (:meth:`loop`); a QoS 1 message is acknowledged to the broker once it returns.
    on_connect : callable
        Called after every connection (to publish the state), in the caller's thread.
    will : (topic, payload), optional
        The last will (retained, QoS 1).
    quiet : bool, default False
        Log nothing (a connection that only checks the broker).
    """

    def __init__(self, client: paho.Client, broker: Broker, subscriptions: Sequence[str],
                 on_message: Callable[[str, bytes, bool], None],
                 on_connect: Callable[[], None], will: tuple[str, str] | None = None,
                 quiet: bool = False) -> None:
        self.client = client
        self.broker = broker
        self.subscriptions = list(subscriptions)
        self._log = _QUIET if quiet else _log
        self.connected = False
        self.connections = 0
        self._on_message = on_message
        self._on_connect = on_connect
        self._events: queue.SimpleQueue[tuple[int, paho.MQTTMessage | None]] = \
            queue.SimpleQueue()
        """(the connection it came by, a message or None: a connection), oldest first."""
        self._threaded = False
        self._refused: str | None = None
        self._failures = 0
        self._lost_at = 0.0
        self._next_report = 0.0
        self._connected_at = 0.0
        self._short = 0
        self._subscribing: dict[int, list[str]] = {}
        if will is not None:
            client.will_set(will[0], will[1], qos=1, retain=True)
        client.manual_ack_set(True)  # acknowledged once journaled (:meth:`_hand`)
        client.reconnect_delay_set(RECONNECT_DELAY_S, RECONNECT_DELAY_S)
        client.on_connect = self._connected
        client.on_connect_fail = self._connect_failed
        client.on_disconnect = self._disconnected
        client.on_subscribe = self._subscribed
        client.on_message = lambda _c, _u, m: self._events.put((self.connections, m))

    # -------------------------------------------------------------- paho's callbacks
    def _connected(self, client: paho.Client, _userdata: Any, _flags: Any, reason: Any,
                   _properties: Any) -> None:
        if reason.is_failure:
            self._refused = str(reason)
            if self.connections:  # at start, start() says it in one line
                self._log.info(f"the broker {self.broker} refused the connection: {reason}")
            return
        self.connected = True
        self.connections += 1
        sock = client.socket()
        if isinstance(sock, socket.socket):  # small messages go out at once (no Nagle)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._connected_at = time.monotonic()
        if self._failures:
            self._log.info(f"connected to {self.broker} (again, after {self._failures} "
                           f"failed tr{'y' if self._failures == 1 else 'ies'}, "
                           f"{time.monotonic() - self._lost_at:.1f} s away)")
        else:
            self._log.info(f"connected to {self.broker}"
                           + (" (again)" if self.connections > 1 else ""))
        self._failures = 0
        if self.subscriptions:
            _, mid = client.subscribe([(t, 1) for t in self.subscriptions])
            if mid is not None:
                self._subscribing[mid] = list(self.subscriptions)
        self._events.put((self.connections, None))

    def _connect_failed(self, _client: paho.Client, _userdata: Any) -> None:
        """paho's try to reconnect found no broker (it tries again)."""
        self._failures += 1
        now = time.monotonic()
        if now >= self._next_report:
            self._log.info(f"cannot reach the broker {self.broker}; trying every "
                           f"{RECONNECT_DELAY_S:g} s" + (f" ({self._failures} tries so far)"
                                                         if self._failures > 1 else ""))
            self._next_report = now + UNREACHABLE_LOG_S

    def _disconnected(self, _client: paho.Client, _userdata: Any, _flags: Any, reason: Any,
                      _properties: Any) -> None:
        if self.connected:
            self._log.info(f"lost the broker {self.broker} ({reason}); reconnecting")
            self._lost_at = time.monotonic()
            self._short_connection(self._lost_at - self._connected_at)
        self.connected = False

    def _short_connection(self, lasted_s: float) -> None:
        """Count the connections the broker closes at once; say the likely cause once."""
        if lasted_s >= SHORT_CONNECTION_S:
            self._short = 0
            return
        self._short += 1
        if self._short == SHORT_CONNECTIONS_HINT:
            self._log.info(f"the broker closed the connection within "
                           f"{SHORT_CONNECTION_S:g} s of accepting it {self._short} times in "
                           "a row: a broker that drops a client for a publication its ACL "
                           "denies does so (mosquitto with max_queued_messages 0); check the "
                           "ACL of the service's user (docs/live.md)")

    def _subscribed(self, _client: paho.Client, _userdata: Any, mid: int, reasons: Any,
                    _properties: Any) -> None:
        topics = self._subscribing.pop(mid, [])
        for topic, reason in zip(topics, reasons, strict=False):
            if reason.is_failure:
                self._log.info(f"the broker refused the subscription to {topic} ({reason}); "
                               "check the ACL")

    # -------------------------------------------------------------- driving
    def start(self, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
        """Connect once, then leave the connection to paho's network thread: a broker
        that cannot be reached, that refuses the credentials or the TLS handshake, or
        that does not answer within ``timeout_s`` is one :class:`GreenlocError` (nothing
        is logged before it)."""
        deadline = time.monotonic() + timeout_s
        self.client.connect_timeout = min(timeout_s, self.client.connect_timeout)
        try:
            self.client.connect(self.broker.host, self.broker.port, KEEPALIVE_S)
        except (OSError, ssl.SSLError, ValueError) as exc:
            raise GreenlocError(connect_error(self.broker, exc)) from None
        while not self.connections:
            code = self.client.loop(timeout=0.05)
            if self.connections:
                break
            if self._refused is not None:
                raise GreenlocError(f"the broker {self.broker} refused the connection "
                                    f"({self._refused}); check --username and --password-file")
            if code not in (paho.MQTT_ERR_SUCCESS, paho.MQTT_ERR_AGAIN):
                raise GreenlocError(f"the broker {self.broker} closed the connection before "
                                    f"accepting it ({paho.error_string(code)}); check "
                                    "--broker, --username and, for mqtts://, --ca-file")
            if time.monotonic() > deadline:
                raise GreenlocError(f"no answer from the broker {self.broker} within "
                                    f"{timeout_s:g} s; is it an MQTT broker?")
        self.client.loop_start()  # accepted once: a loss from now on is paho's to reconnect
        self._threaded = True

    def loop(self, timeout_s: float) -> None:
        """Hand what came since the last call to the caller (each message to
        ``on_message``, each connection to ``on_connect``), at most :data:`MAX_HANDED`
        messages; wait up to ``timeout_s`` for the first."""
        for handed in range(MAX_HANDED):
            try:
                session, message = (self._events.get(timeout=timeout_s)
                                    if handed == 0 and timeout_s > 0
                                    else self._events.get_nowait())
            except queue.Empty:
                return
            if message is None:
                self._on_connect()
                continue
            self._on_message(message.topic, bytes(message.payload), bool(message.dup))
            if message.qos and session == self.connections:  # by this connection: taken
                self.client.ack(message.mid, message.qos)

    def publish(self, topic: str, payload: str, *, retain: bool = False, qos: int = 0) -> None:
        """Send one message (QoS 0 ones are dropped while the broker is away)."""
        self.client.publish(topic, payload, qos=qos, retain=retain)

    def stop(self, last: Sequence[tuple[str, str]] = ()) -> None:
        """Publish ``last`` (QoS 1; the final one, the status, retained), wait up to 2 s
        for the broker to take them, and disconnect cleanly."""
        if self.connected and last:
            infos = [self.client.publish(topic, payload, qos=1, retain=i == len(last) - 1)
                     for i, (topic, payload) in enumerate(last)]
            deadline = time.monotonic() + 2.0
            while not all(i.is_published() for i in infos) and time.monotonic() < deadline \
                    and self.connected:
                time.sleep(0.02)
        self.connected = False
        if self._threaded:
            self.client.disconnect()
            self.client.loop_stop()
            return
        try:  # never handed to paho's thread (a probe, a failed start)
            self.client.disconnect()
            self.client.loop(0.01)
        except (OSError, ValueError):
            pass
