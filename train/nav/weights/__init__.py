"""Named weight sets that training recipes start from (not served: the drone and the edge
load ``a3d/nav/weights``). ``v2/`` is model v2, the parent the shipped recipe fine-tunes
(see its ``manifest.json`` and docs/model_card.md, "How to reproduce")."""
