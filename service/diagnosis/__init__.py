"""Online collision detection and identification, CDI (SPEC §3, dissertation Ch. 4).

features (the 18 per-joint features #1–#18, batch and incremental) → classifier (numpy forward
pass of an exported scikit-learn model) → diagnoser (posterior over the last s predictions,
(4.4)–(4.6), or Algorithm 1) → runtime (``CdiRuntime``, what the daemon calls once per cycle).
``training`` builds the model file from a data set (``safehrc train fit``).
"""

from __future__ import annotations

CLASSES: tuple[str, ...] = ("collision", "contact", "free")
"""Class names in code order (CDI contract); never rely on the dissertation's ±1 codes."""

COLLISION, CONTACT, FREE = 0, 1, 2
