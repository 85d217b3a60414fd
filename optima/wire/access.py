"""Who may send and receive what: Zenoh user/password authentication and access-control rules.

One Zenoh user per service kind (actor, inference, buffer, learner) plus `launcher` (the monitor). The router
holds a dictionary of their passwords and denies by default; the rules allowing each message are derived from
the topology table (`TOPOLOGY`'s senders and receivers), so only the learner may publish weights, only actors
may send segments and ask for actions, only the buffer may answer batch requests, only inference may answer
action requests, and a service may publish status and liveliness only under its own name. Zenoh applies a
rule where a message enters the router (ingress, what a user sends) and where it leaves (egress, what a user
is delivered), so every route needs both sides.

Credentials live in one folder: `users.txt` (the router's dictionary, `user:password` lines) and
`<user>.password` for each user, all readable by their owner only. `optima train` generates a fresh folder
per run (`transport.credentials: generate`); compose and Kubernetes mount one as a secret.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

from optima.configtools import ConfigError
from optima.wire.keys import SERVICES, TOPOLOGY, KeySpace, Route

USERS = SERVICES
DICTIONARY = "users.txt"


def generate_credentials(folder: Path) -> Path:
    """A fresh password per user in `folder` (created 0700, files 0600); returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    folder.chmod(stat.S_IRWXU)
    passwords = {user: secrets.token_urlsafe(24) for user in USERS}
    for name, text in {DICTIONARY: "".join(f"{u}:{p}\n" for u, p in passwords.items()),
                       **{f"{u}.password": p for u, p in passwords.items()}}.items():
        path = folder / name
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(text)
    return folder


def password(folder: str, user: str) -> str:
    path = Path(folder) / f"{user}.password"
    try:
        value = path.read_text().strip()
    except OSError as exc:
        raise ConfigError(f"transport.credentials: cannot read {path} ({exc.strerror})") from None
    if not value:
        raise ConfigError(f"transport.credentials: {path} is empty")
    return value


def dictionary(folder: str) -> str:
    path = Path(folder) / DICTIONARY
    if not path.is_file():
        raise ConfigError(f"transport.credentials: {path} (the router's user:password dictionary) is missing")
    return str(path.resolve())


def _keys(route: Route, keys: KeySpace, user: str | None) -> list[str]:
    """The route's key; where it has a {service} part, a sender gets only the keys of its own name."""
    if "{service}" in route.pattern and user is not None:
        return [keys.key(route.name, service=user)]
    return [keys.key(route.name)]


def _rules(route: Route) -> list[tuple[str, str, tuple[str, ...]]]:
    """(side, flow, messages) for one route; side is 'senders' or 'receivers'."""
    if route.kind == "pub/sub":
        # a declared publisher sends only once it knows a matching subscriber: senders see the declarations
        return [("senders", "ingress", ("put",)), ("senders", "egress", ("declare_subscriber",)),
                ("receivers", "ingress", ("declare_subscriber",)),
                ("receivers", "egress", ("put", "declare_subscriber"))]
    if route.kind == "query":
        return [("senders", "ingress", ("query",)), ("senders", "egress", ("reply", "declare_queryable")),
                ("receivers", "ingress", ("declare_queryable", "reply")), ("receivers", "egress", ("query",))]
    return [("senders", "ingress", ("liveliness_token",)),
            ("receivers", "ingress", ("declare_liveliness_subscriber", "liveliness_query")),
            ("receivers", "egress", ("liveliness_token", "declare_liveliness_subscriber"))]


def access_control(run: str) -> dict:
    """Zenoh's `access_control` section for the router of run `run`: deny unless the topology allows it."""
    keys = KeySpace(run)
    rules, policies = [], {user: [] for user in USERS}
    for route in TOPOLOGY:
        for side, flow, messages in _rules(route):
            for user in getattr(route, side):
                rule_id = f"{route.name}-{side}-{flow}-{user}"
                own = user if side == "senders" and flow == "ingress" else None  # what it sends: its own keys
                rules.append({"id": rule_id, "permission": "allow", "flows": [flow], "messages": list(messages),
                              "key_exprs": _keys(route, keys, own)})
                policies[user].append(rule_id)
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": [{"id": user, "usernames": [user]} for user in USERS],
            "policies": [{"rules": ids, "subjects": [user]} for user, ids in policies.items() if ids]}
