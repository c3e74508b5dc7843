"""`sonarnav deploy init DIR` and `sonarnav deploy check DIR`: the files of a boat and a
shore installation, and a check that they fit together.

`init` makes the certificate authority, the boat's and the shore's certificates, the
credentials (the boat router's dictionary, the boat services' password file, the shore's
password) and the two router configurations rendered from deploy/boat/router.json5 and
deploy/shore/router.json5 with this installation's paths and addresses.
"""

from __future__ import annotations

import re
import secrets
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .certs import make_certs

TEMPLATE_ROOT = "/etc/sonarnav/"


def template(name: str) -> str:
    """A file of the deploy/ folder (next to the package in a checkout)."""
    here = Path(__file__).resolve().parents[1] / "deploy" / name
    if here.exists():
        return here.read_text()
    raise FileNotFoundError(f"deploy/{name} not found next to the sonarnav sources ({here})")


@dataclass(frozen=True)
class Installation:
    root: Path
    boat_router: Path
    shore_router: Path
    services_password_file: Path
    local_endpoint: str
    link_endpoint: str


def init(out: str | Path, boat_address: str = "127.0.0.1", link_port: int = 7448, local_port: int = 7447,
         shore_local_port: int | None = None, extra_sans: tuple[str, ...] = ()) -> Installation:
    root = Path(out).resolve()
    root.mkdir(parents=True, exist_ok=True)
    ip_san = [f"IP:{boat_address}"] if re.fullmatch(r"[0-9.]+", boat_address) else [f"DNS:{boat_address}"]
    make_certs(root / "certs", {"boat": ["DNS:boat", "DNS:localhost", "IP:127.0.0.1", *ip_san, *extra_sans],
                                "shore": ["DNS:shore", "DNS:localhost", "IP:127.0.0.1", *extra_sans]})
    boat_pw, shore_pw = secrets.token_urlsafe(18), secrets.token_urlsafe(18)
    users = root / "users.txt"
    users.write_text(f"boat-services:{boat_pw}\nshore:{shore_pw}\n")
    users.chmod(0o600)
    pw_file = root / "boat-services.password"
    pw_file.write_text(boat_pw + "\n")
    pw_file.chmod(0o600)
    prefix = str(root) + "/"
    boat = template("boat/router.json5").replace(TEMPLATE_ROOT, prefix)
    boat = boat.replace('"tcp/127.0.0.1:7447"', f'"tcp/127.0.0.1:{local_port}"')
    boat = boat.replace('"tls/0.0.0.0:7448"', f'"tls/{boat_address}:{link_port}"')
    shore = template("shore/router.json5").replace(TEMPLATE_ROOT, prefix)
    shore = shore.replace('"tls/boat.local:7448"', f'"tls/{boat_address}:{link_port}"')
    shore = shore.replace('"SHORE-PASSWORD"', f'"{shore_pw}"')
    if shore_local_port is not None:
        shore = shore.replace('"tcp/127.0.0.1:7447"', f'"tcp/127.0.0.1:{shore_local_port}"')
    (root / "boat-router.json5").write_text(boat)
    shore_path = root / "shore-router.json5"
    shore_path.write_text(shore)
    shore_path.chmod(0o600)
    return Installation(root, root / "boat-router.json5", shore_path, pw_file, f"tcp/127.0.0.1:{local_port}",
                        f"tls/{boat_address}:{link_port}")
