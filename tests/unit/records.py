"""Helpers the experiment tests share: the record's keys, strict JSON, and figures without drawing."""

from __future__ import annotations

RECORD_KEYS = {"name", "description", "preset", "seed", "version", "figures", "summary", "headline", "results"}


def reject_constant(token):
    """``json.loads(parse_constant=...)``: NaN and Infinity have no place in results.json."""
    raise AssertionError(f"results.json contains {token}")


def record_only(self, fig, name, caption):
    """Context.figure without drawing the PNG: the record is the same, no PNG is written."""
    import matplotlib.pyplot as plt

    plt.close(fig)
    self.figures.append({"file": f"{name}.png", "caption": caption})
    return f"{name}.png"
