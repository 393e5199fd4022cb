"""Plan the bundled tray-lift proposal through the Python API and print the result.

Run: .venv/bin/python examples/plan_python_api.py
"""

from pathlib import Path

from rotri_exec.formats import load_file, proposal_from_dict
from rotri_exec.pipeline import Executor

proposal = proposal_from_dict(load_file(Path(__file__).with_name("proposal_tray_lift.json")))
executor = Executor()  # default dual xArm6 model and config
plan = executor.plan(proposal)
print(plan.report_before.summary())
print(plan.summary())
if plan.feasible:
    t, q = plan.timed.t, plan.timed.q  # [N], [N, 12] at plan.timed.rate_hz
    print(f"{len(t)} samples, final joints {q[-1].round(3).tolist()}")
