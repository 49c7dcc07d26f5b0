"""The shipped weight set (see ``manifest.json`` and docs/model_card.md)."""
