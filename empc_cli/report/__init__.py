"""Figures, tables, the gallery and the report, drawn from run outputs only (never from
typed-in numbers). The shared pieces (``style``, ``tables``, ``diagrams``, ``robustness``)
know no study; ``catalogue``, ``records``, ``gallery``, ``markdown``, ``documents`` and
``ledger`` reach the studies through the registry."""
