"""Write examples/proposal_go_around.json: a proposal the QP cannot fix.

The left TCP is proposed straight through the right gripper, which stands still
(rotri_exec.projection.cases.go_around_case): the projection meets a local minimum
and the executor's OMPL fallback plans the left arm around the right one.

Run: python examples/make_go_around_proposal.py
"""

import json
from pathlib import Path

from rotri_exec.formats import proposal_to_dict, to_jsonable
from rotri_exec.model import DualArmModel
from rotri_exec.projection.cases import go_around_case


def main() -> None:
    case = go_around_case(DualArmModel.load())
    d = proposal_to_dict(case.proposal)
    d["scene"] = {"objects": [], "held": {"left": None, "right": None}}
    out = Path(__file__).resolve().parent / "proposal_go_around.json"
    out.write_text(json.dumps(to_jsonable(d)) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
