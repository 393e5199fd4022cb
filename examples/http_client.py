"""Send the bundled proposal to a running service (`rotri-exec serve`) and print the status.

Run: .venv/bin/rotri-exec serve &   then   .venv/bin/python examples/http_client.py [URL] [TOKEN]
"""

import json
import sys
from pathlib import Path

import httpx

url = sys.argv[1] if len(sys.argv) > 1 else "http://127.0.0.1:8000"
headers = {"Authorization": f"Bearer {sys.argv[2]}"} if len(sys.argv) > 2 else {}
body = json.loads(Path(__file__).with_name("proposal_tray_lift.json").read_text())
print(httpx.get(f"{url}/v1/health").json())
r = httpx.post(f"{url}/v1/plan", json=body, headers=headers, timeout=60)
plan = r.json()
print(r.status_code, plan.get("status"), plan.get("reason"), f"{len(plan.get('t', []))} samples")
