"""``python -m agents.evaluate``: a quick look at the shipped reserve policy (5 episodes, as JSON)."""

from __future__ import annotations

import json

from agents.evaluate.policy import evaluate_model

if __name__ == "__main__":  # pragma: no cover
    print(json.dumps(evaluate_model("policies/kiwi_tall-reserve", 5), indent=1))
