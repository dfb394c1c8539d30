"""Evaluate a trained policy: ``kiwi evaluate MODEL`` (the command's help: :mod:`agents.evaluate.cli`).

:func:`evaluate_model` loads a policy written by ``kiwi train`` (its weights,
without unpickling: :func:`agents.policy_io.load_policy`) and runs seeded
deterministic episodes through the shield it was trained with (read by
:func:`trained_with` from the ``config.yaml`` beside it), or another one.
``policy`` holds the evaluation, ``cli`` the thin ``kiwi evaluate`` parser.
"""

from __future__ import annotations

from agents.evaluate.cli import add_parser
from agents.evaluate.policy import evaluate_model, format_result, trained_with

__all__ = ["add_parser", "evaluate_model", "format_result", "trained_with"]
