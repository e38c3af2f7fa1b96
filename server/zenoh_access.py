"""The router the base station embeds, and who may use it.

With `zenoh_auth` (the default) the router accepts only the credentials in its file
(`<data_dir>/zenoh/credentials.txt`, mode 0600: the base station's own and each registered
vehicle's, `user:password` in clear, as Zenoh's usrpwd reads them; the database keeps only
argon2 hashes) and applies an access control list made from it: a vehicle may put, subscribe,
query, answer and hold liveliness tokens only under `agbot/<farm>/<its id>/**`, the base
station under all of `agbot/<farm>/**`; everything else is denied. The bridge is the router's
client like the vehicles, with the base's credentials.

Zenoh reads both files when the router opens only. A vehicle registered later gets in when the
router reopens: at once if no job is running (connected clients reconnect within about a
second by themselves), else as soon as none is (`pending`): a running vehicle is never cut off.
"""

from __future__ import annotations

import logging
import os
import re
import secrets
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from protocol.transport import ZenohEndpoints
from server.files import private_dir
from transport import ZenohLink

log = logging.getLogger(__name__)
BASE_USER = "base"
_MESSAGES = [
    "put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
    "liveliness_token", "declare_liveliness_subscriber", "liveliness_query",
]  # fmt: skip
_USER = re.compile(r"^[a-z0-9][a-z0-9_-]{0,62}$")


def loopback(endpoint: str) -> str:
    """Where a client on this machine reaches a router listening on `endpoint`."""
    proto, _, addr = endpoint.partition("/")
    host, _, port = addr.rpartition(":")
    if host in ("0.0.0.0", ""):
        host = "127.0.0.1"
    elif host in ("[::]", "::"):
        host = "[::1]"
    return f"{proto}/{host}:{port}"


class Credentials:
    """The router's credentials file: one `user:password` line each, the base's first."""

    def __init__(self, path: Path) -> None:
        self.path = path
        if not path.exists():
            self._write({BASE_USER: secrets.token_urlsafe(24)})

    def users(self) -> dict[str, str]:
        out = {}
        for line in self.path.read_text(encoding="utf-8").splitlines():
            user, sep, password = line.partition(":")
            if sep and user:
                out[user] = password
        return out

    def set(self, user: str, password: str) -> None:
        if not _USER.match(user) or user == BASE_USER:
            raise ValueError(f"{user!r} cannot be a vehicle's Zenoh user")
        if ":" in password or "\n" in password:
            raise ValueError("a Zenoh password may not hold ':' or a line break")
        users = self.users()
        users[user] = password
        self._write(users)

    def _write(self, users: dict[str, str]) -> None:
        private_dir(self.path.parent)
        tmp = self.path.with_suffix(".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.writelines(f"{u}:{p}\n" for u, p in users.items())
            f.flush()
            os.fsync(f.fileno())
        tmp.replace(self.path)


def access_control(farm: str, vehicles: list[str]) -> dict[str, Any]:
    """Zenoh's ACL: each vehicle its own keys, the base station the farm's."""
    rules = [
        {"id": f"keys-{v}", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": _MESSAGES, "key_exprs": [f"agbot/{farm}/{v}/**"]}
        for v in vehicles
    ]  # fmt: skip
    rules.append(
        {"id": "keys-base", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": _MESSAGES, "key_exprs": [f"agbot/{farm}/**"]}
    )  # fmt: skip
    # a vehicle must see the base's declarations (`agbot/<farm>/*/telemetry`, wider than its
    # keys), or its publishers find no subscriber and send nothing; the data stays its own
    rules.append(
        {"id": "see-base", "permission": "allow", "flows": ["egress"],
         "messages": ["declare_subscriber", "declare_queryable"],
         "key_exprs": [f"agbot/{farm}/**"]}
    )  # fmt: skip
    subjects = [{"id": f"vehicle-{v}", "usernames": [v]} for v in vehicles]
    subjects.append({"id": "base", "usernames": [BASE_USER]})
    policies = [
        {"rules": [f"keys-{v}", "see-base"], "subjects": [f"vehicle-{v}"]} for v in vehicles
    ]
    policies.append({"rules": ["keys-base"], "subjects": ["base"]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


class RouterHost:
    """The embedded router with credentials and access control, reopened to let in vehicles
    registered since it opened, when `busy()` (a job running) says it may."""

    def __init__(
        self,
        *,
        data_dir: Path,
        farm: str,
        listen: list[str],
        busy: Callable[[], bool],
        ping: str | None = None,
        period_s: float = 1.0,
    ) -> None:
        """`ping`: a key the bridge answers on; after reopening, the router is ready when a
        fresh client gets its answer (the bridge has reconnected and declared again)."""
        self.farm = farm
        self.ping = ping
        self.listen = listen
        self.busy = busy
        self.credentials = Credentials(data_dir / "zenoh" / "credentials.txt")
        self._router_password = secrets.token_urlsafe(24)  # only for routers it meets
        self._lock = threading.Lock()
        self._router: ZenohLink | None = None
        self.pending = False
        self.opened = 0
        self._stop = threading.Event()
        self._period_s = period_s
        self._thread = threading.Thread(target=self._run, name="zenoh-router", daemon=True)

    def start(self) -> None:
        self._open()
        self._thread.start()

    def client_endpoints(self, user: str = BASE_USER) -> ZenohEndpoints:
        """A client of this router on this machine, as `user` (the base by default)."""
        return ZenohEndpoints(
            mode="client",
            connect=[loopback(e) for e in self.listen],
            user=user,
            password=self.credentials.users()[user],
        )

    def add_vehicle(self, user: str, password: str) -> bool:
        """Let `user` in; True if the router let it in already (it was idle)."""
        self.credentials.set(user, password)
        with self._lock:
            self.pending = True
        return self.reload_if_idle()

    def reload_if_idle(self) -> bool:
        with self._lock:
            if not self.pending:
                return True
            if self.busy():
                return False
            self._close()
            self._open()
            self.pending = False
        self.wait_ready()
        return True

    def wait_ready(self, timeout_s: float = 10.0) -> bool:
        """Until the bridge answers `ping` through the router (True), or the timeout."""
        if self.ping is None:
            return True
        deadline = time.monotonic() + timeout_s
        probe = ZenohLink(self.client_endpoints())
        try:
            while time.monotonic() < deadline:
                if any(not r.error for r in probe.query(self.ping, timeout_s=0.5)):
                    return True
                time.sleep(0.05)
        finally:
            probe.close()
        log.warning("the bridge did not answer through the reopened router")
        return False

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(5.0)
        with self._lock:
            self._close()

    def _endpoints(self) -> ZenohEndpoints:
        vehicles = sorted(u for u in self.credentials.users() if u != BASE_USER)
        return ZenohEndpoints(
            mode="router",
            listen=self.listen,
            user="router",
            password=self._router_password,
            credentials_file=str(self.credentials.path),
            access_control=access_control(self.farm, vehicles),
        )

    def _open(self) -> None:
        self._router = ZenohLink(self._endpoints())
        self.opened += 1
        log.info("Zenoh router on %s (opened %d times)", ", ".join(self.listen), self.opened)

    def _close(self) -> None:
        if self._router is not None:
            self._router.close()
            self._router = None

    def _run(self) -> None:
        while not self._stop.wait(self._period_s):
            try:
                if self.pending:
                    self.reload_if_idle()
            except Exception:  # try again next round; the old router stays up meanwhile
                log.exception("the Zenoh router could not reopen")
