"""A run's access control: one Zenoh user per component, each with a random password,
and a router ACL that lets each do exactly what its role needs, nothing else.

Every key of a run lies under ``moomdp/<run-id>/``. What each role puts, subscribes
to and declares (``Grants``) is written out once here, from the components' own use
of the keys; :func:`secure_setup` turns the run's components into Zenoh JSON5
configurations: the router's (listen endpoint, user/password authentication against
a credentials file, the ACL with ``default_permission: deny``) and one client
configuration per component. The router then drops, at its door, a put on a key that
is not the sender's (an agent acting for another, anyone but the env server sending
``state``), a liveliness token under another component's ``alive/<role>/<id>``, and
everything from a client without credentials.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from moomdp.core.protocol import Keys


@dataclass(frozen=True)
class Grants:
    """What one component may do, as key expressions: ``put`` (ingress puts), ``receive``
    (the subscriptions it declares, and the puts delivered to it), ``tokens`` (liveliness
    tokens it declares, and looks up before it does), ``watch`` (liveliness it
    subscribes to)."""

    put: tuple[str, ...]
    receive: tuple[str, ...]
    tokens: tuple[str, ...]
    watch: tuple[str, ...] = ()


def grants(run_id: str, role: str, ident: str) -> Grants:
    """The grants of component ``ident`` in role ``role`` (``orchestrator``,
    ``env-server``, ``agent`` or ``watch``) of run ``run_id``."""
    k = Keys(run_id)
    orchestrator = k.alive("orchestrator", "orchestrator")

    def participant(ident: str) -> tuple[str, ...]:
        return (k.ready(ident), k.ack(ident), k.report(ident))

    if role == "orchestrator":
        return Grants(
            put=(k.config, k.episodes, k.control),
            receive=(*participant("*"), k.result),
            tokens=(orchestrator,),
            watch=(k.alive_all,),
        )
    if role == "env-server":
        return Grants(
            put=(k.state, k.view, k.result, *participant(ident)),
            receive=(k.config, k.control, k.episodes, k.actions),
            tokens=(k.alive("env-server", ident),),
            watch=(orchestrator,),
        )
    if role == "agent":
        return Grants(
            put=(k.action(ident), *participant(ident)),
            receive=(k.config, k.control, k.state),
            tokens=(k.alive("agent", ident),),
            watch=(orchestrator,),
        )
    if role == "watch":
        return Grants(
            put=(), receive=(k.config, k.view, k.result, k.control), tokens=(k.alive("watch", "*"),)
        )
    raise ValueError(f"unknown role {role!r}")


def components(agent_ids: Sequence[str]) -> dict[str, str]:
    """Every user of a run, by name, with its role: the watch user is for viewers."""
    return {
        "env-server": "env-server",
        "orchestrator": "orchestrator",
        **dict.fromkeys(agent_ids, "agent"),
        "watch": "watch",
    }


def acl(run_id: str, users: dict[str, str]) -> dict:
    """The router's ``access_control`` section for ``users`` (name -> role)."""
    rules, subjects, policies = [], [], []
    for name, role in users.items():
        g = grants(run_id, role, name)
        own = [
            (f"{name}/put", ["ingress"], ["put"], g.put),
            # a publisher sends only once the router has told it of a matching subscriber
            # (``action/*`` for an agent's ``action/<id>``): declarations carry no data
            (f"{name}/put-to", ["egress"], ["declare_subscriber"], (f"{Keys(run_id).root}/**",)),
            (f"{name}/subscribe", ["ingress"], ["declare_subscriber"], g.receive),
            (f"{name}/receive", ["egress"], ["put"], g.receive),
            (f"{name}/tokens", ["ingress"], ["liveliness_token", "liveliness_query"], g.tokens),
            (f"{name}/tokens-back", ["egress"], ["reply"], g.tokens),
            (f"{name}/watch", ["ingress"], ["declare_liveliness_subscriber"], g.watch),
            (f"{name}/watch-back", ["egress"], ["liveliness_token", "reply"], g.watch),
        ]
        ids = []
        for rule_id, flows, messages, keys in own:
            if keys:
                rules.append(
                    {
                        "id": rule_id,
                        "permission": "allow",
                        "flows": flows,
                        "messages": messages,
                        "key_exprs": list(keys),
                    }
                )
                ids.append(rule_id)
        subjects.append({"id": name, "usernames": [name]})
        policies.append({"rules": ids, "subjects": [name]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def secure_setup(
    run_id: str, agent_ids: Sequence[str], listen: str, connect: str, credentials: Path
) -> tuple[dict[str, dict], dict[str, str]]:
    """The Zenoh configurations of a secured run, and its passwords.

    Args:
        listen: the router's listen endpoint.
        connect: the endpoint the components connect to (the same address, or the
            router's address as the clients see it).
        credentials: where the router reads the ``user:password`` file from.

    Returns:
        ({"router": config, <user>: config, ...}, {user: password})
    """
    users = components(agent_ids)
    passwords = {name: secrets.token_urlsafe(24) for name in users}
    quiet = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}
    configs: dict[str, dict] = {
        "router": {
            "mode": "router",
            "listen": {"endpoints": [listen]},
            "scouting": quiet,
            "transport": {"auth": {"usrpwd": {"dictionary_file": str(credentials)}}},
            "access_control": acl(run_id, users),
        }
    }
    for name in users:
        configs[name] = {
            "mode": "client",
            "connect": {"endpoints": [connect]},
            "scouting": quiet,
            "transport": {"auth": {"usrpwd": {"user": name, "password": passwords[name]}}},
        }
    return configs, passwords


def write_secure_setup(out: Path, run_id: str, agent_ids: Sequence[str], listen: str, connect: str) -> None:
    """Write :func:`secure_setup`'s files into ``out`` (made, like every file in it,
    readable by the owner alone): ``router.json5``, ``<user>.json5`` per component
    and ``credentials.txt``."""
    out.mkdir(parents=True, exist_ok=True)
    os.chmod(out, 0o700)
    credentials = out / "credentials.txt"
    configs, passwords = secure_setup(run_id, agent_ids, listen, connect, credentials.resolve())
    _private(credentials, "".join(f"{user}:{password}\n" for user, password in passwords.items()))
    for name, config in configs.items():
        _private(out / f"{name}.json5", json.dumps(config, indent=2) + "\n")


def _private(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(path, 0o600)  # an existing file keeps its mode through O_CREAT
