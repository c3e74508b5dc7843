"""`sonarnav deploy`: a boat's and a shore station's keys and files."""

from __future__ import annotations

NAMES = ("deploy",)


def add(sub) -> None:
    dp = sub.add_parser("deploy", help="boat and shore installations: make their keys, check their files")
    dp_sub = dp.add_subparsers(dest="action", required=True, metavar="ACTION")
    di = dp_sub.add_parser("init", help="certificates, credentials and router configs for a new installation",
                           description="Writes DIR/certs/ (CA, boat, shore), DIR/users.txt, "
                           "DIR/boat-services.password, DIR/boat-router.json5 and DIR/shore-router.json5, rendered "
                           "from deploy/boat and deploy/shore. Copy them to /etc/sonarnav/ on each machine.")
    di.add_argument("dir")
    di.add_argument("--boat-address", required=True, help="the boat's address (or name) on the radio link")
    dc = dp_sub.add_parser("check", help="validate a deployment directory (deploy/boat, deploy/shore)",
                           description="Every service's config parses, the keys they subscribe are published "
                           "(or declared external), the systemd target runs them, and the boat router's access "
                           "control covers them.")
    dc.add_argument("dir")


def run(args) -> int:
    from ..field import deploy

    if args.action == "init":
        inst = deploy.init(args.dir, boat_address=args.boat_address)
        print(f"wrote {inst.root}: certs/, users.txt, boat-services.password, boat-router.json5, "
              f"shore-router.json5\nboat: /etc/sonarnav/ gets certs/ca.pem, certs/boat.*, users.txt, "
              f"boat-services.password, boat-router.json5\nshore: /etc/sonarnav/ gets certs/ca.pem, "
              f"certs/shore.*, shore-router.json5")
        return 0
    errors, notes = deploy.check(args.dir)
    for n in notes:
        print(f"note: {n}")
    for e in errors:
        print(f"error: {e}")
    print(f"{args.dir}: {'OK' if not errors else f'{len(errors)} error(s)'}")
    return 0 if not errors else 1
