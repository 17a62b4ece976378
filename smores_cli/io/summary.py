"""A short human-readable summary of a plan document (for ``smores summary`` and ``make demo``)."""

from __future__ import annotations

__all__ = ["summary_text"]


def summary_text(doc: dict) -> str:
    """Render a ``smores.plan/1`` document as a few lines of text."""
    n = len(doc["topology"]["modules"])
    helpers = [h["id"] for h in doc["initial"].get("helpers", [])]
    lines = [
        f"plan {doc['name']!r}: {n} modules, {len(doc['topology']['connections'])} connections, "
        f"module width {doc['module_width']} m" + (f", helpers {', '.join(map(str, helpers))}" if helpers else ""),
        f"root: target {doc['root']['target']!r} -> module {doc['root']['module']!r} (Algorithm 1, Eq. 3)",
        "assignment f: V -> M: " + ", ".join(f"{v}->{m}" for v, m in doc["assignment"].items()),
        f"assignment cost: {doc['assignment_cost']:.4f} m (sum of centre distances)",
        f"{len(doc['groups'])} action groups (Algorithm 2):",
    ]
    short = {"TOP": "T", "BOTTOM": "B", "LEFT": "L", "RIGHT": "R"}
    for i, g in enumerate(doc["groups"], 1):
        acts = ", ".join(
            f"({a['module']}, {short[a['face']]}, {a['to']}, {short[a['to_face']]})"
            + (f" helped by {a['helper']}" if a["helper"] is not None else "")
            for a in g["actions"]
        )
        lines.append(f"  {i}. depth {g['depth']}: {acts}")
    if "makespan" in doc:
        lines.append(f"makespan: {doc['makespan']:.1f} s")
    return "\n".join(lines)
