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
    if "deploy" in doc:
        lines.extend(_deploy_lines(doc["deploy"]))
    return "\n".join(lines)


def _deploy_lines(d: dict) -> list:
    """The deploy phase: duration, the joints it moves, the worst load against its limit."""
    moved = ", ".join(f"{t['dof'].upper()} of {t['module']}" for t in d["trajectories"]) or "none"
    lines = [(f"deploy: {d['duration']:.2f} s ({d['staging'] or 'nothing moves'}, joints at most "
             f"{d['joint_speed']:g} rad/s), joints moved: {moved}")]
    check = d.get("check") or {}
    j, c = check.get("peak_joint"), check.get("peak_connection")
    if j:
        lines.append(f"  peak joint load: {j['dof']} of module {j['module']!r} {j['torque']:.2f} N m of "
                     f"{j['limit']:g} N m ({j['torque'] / j['limit']:.0%}) at t = {j['time']:.2f} s")
    if c:
        ratio = max(c["pull"] / c["pull_limit"], c["bending"] / c["bending_limit"])
        lines.append(f"  peak connector load: {c['a']!r}.{c['face_a']}-{c['b']!r}.{c['face_b']} bending "
                     f"{c['bending']:.2f} N m of {c['bending_limit']:g}, pull {c['pull']:.1f} N of "
                     f"{c['pull_limit']:g} ({ratio:.0%}) at t = {c['time']:.2f} s")
    return lines
