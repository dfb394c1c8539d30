"""kiwi_tools: what measures and the command line on top.

The benchmark and its figures, ``kiwi stress``, ``kiwi perf``, ``kiwi limits``,
the simulator's validation against the model, learning curves, videos, and the
``kiwi`` command (:mod:`kiwi_tools.cli`). It imports :mod:`agents`,
:mod:`kiwi_env`, :mod:`shields` and :mod:`kiwi_model`; none of them imports it.
"""
