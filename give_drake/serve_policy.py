"""Serve one of the project's policies over openpi's websocket protocol.

    python -m give_drake.serve_policy --policy grounded --port 8000

Any non-privileged backend (``hold``, ``grounded``, ``flow``) can be served; the
station then runs against it with ``policy: {backend: openpi, openpi: {host, port}}``
exactly as against an openpi server, and openpi's own ``WebsocketClientPolicy``
can talk to it.  The scenario's ``policy`` section sets the horizon, step and the
openpi mapping (action space, image keys).  ``GET /healthz`` answers OK.

The backend is built from ``--scenario``: serve ``grounded`` with the station's own
scenario file (it reads the head camera's intrinsics, the table, ``vgp.mode`` and
``prompt.backend`` from it).  Its metadata asks the client for the GIVE extras and
carries those fields; a client running another scenario refuses the server.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from give_drake.common.paths import DIAGRAMS_DIR


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True, help="backend to serve (not 'expert')")
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on")
    parser.add_argument("--port", type=int, default=8000, help="TCP port (0: any free port)")
    parser.add_argument("--scenario", type=Path, default=DIAGRAMS_DIR / "handover.yaml",
                        help="scenario whose policy section configures the backend")
    parser.add_argument("--api-key-env", default="",
                        help="environment variable holding the API key clients must send")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    from give_drake.policy.openpi.server import NotServable, PolicyServer, backend_policy_factory
    from give_drake.scenario import ScenarioError, load_scenario

    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    try:
        make_policy = backend_policy_factory(args.policy, load_scenario(args.scenario))
        server = PolicyServer(make_policy, args.host, args.port, args.api_key_env)
    except (ScenarioError, NotServable, ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"serving policy '{args.policy}' on ws://{args.host}:{server.port} "
          f"(health: http://{args.host}:{server.port}/healthz)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        server.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
