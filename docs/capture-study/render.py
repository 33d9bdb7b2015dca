"""Render the study outputs in this directory (``<scenario>.<law>.jsonl`` from ``tugswarm study ... --json``).

``python docs/capture-study/render.py`` prints, per scenario, the exact text table ``tugswarm study`` prints
without ``--json`` (``tugswarm.study._table`` on the same rows), then a markdown summary against issue 6's
targets. Rows written before the JSON had ``min_pair_clearance`` / ``spacing_floor_m`` get them from the
config (centre distance - 2 robot_radius; dmin - controller.spacing_tolerance_m); ``spacing_violations`` is
then only known to be 0 when the run's smallest clearance is at or above the floor.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from tugswarm.config import load_config
from tugswarm.study import _table

LABELS = {"capture-norelay": "capture, relay off (50ff1f1)", "capture-s8": "capture, session 8 (cbbd731)"}
"""Row files of the capture law run with options or at an earlier commit (file tag -> the name shown).
``capture`` is the default law (session 9: relay, kept point 1.25 s, value pick, funnel 2.0, sweep memory, gap
hints and the hint hold); ``capture-s8`` the default of session 8 (without the hold); ``capture-norelay`` the
default before session 7. Session 7's default rows (``capture-s7-184b99a``) and the relay rows of sessions 5-7
(875ee4e, a86035c, b5900cb, the memory at 1.0 s and 2.0 s) are in ``older-laws/``, see each row's meta."""
HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def _config(name: str) -> Path:
    base = name.split(".")[0].split("-")[0]
    path = ROOT / "configs" / "scenarios" / f"{base}.toml"
    return path if path.exists() else ROOT / "configs" / f"{base}.toml"


def load(path: Path) -> list[dict]:
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    cfg = load_config(_config(path.name))
    for r in rows:
        if "min_pair_clearance" not in r:
            r["min_pair_clearance"] = r["min_pair_distance"] - 2 * cfg.field.robot_radius
            r["spacing_floor_m"] = cfg.field.dmin - cfg.controller.spacing_tolerance_m
            r["spacing_violations"] = 0 if r["min_pair_clearance"] >= r["spacing_floor_m"] else None
    return rows


def _q(d: dict | None, spec: str = ".3f") -> str:
    if not d or d.get("median") is None:
        return "-"
    return f"{d['median']:{spec}} [{d['q10']:{spec}}, {d['q90']:{spec}}]"


def main() -> int:
    """Tables per scenario from ``<scenario>.<law>.jsonl`` (one law per run; same seed, so the same starts)."""
    groups: dict[str, list[Path]] = {}
    for path in sorted(HERE.glob("*.jsonl")):
        groups.setdefault(path.name.split(".")[0], []).append(path)
    order = sorted(groups, key=lambda k: (k.startswith("fig6"), k))
    summary = ["| scenario | law | trials | capture rate | all attached | collisions | min clearance (floor) "
               "| t / bound median [q10, q90] | q/q* median [q10, q90], min |",
               "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for scenario in order:
        rows, metas = [], []
        for path in sorted(groups[scenario], key=lambda p: (p.name.split(".")[1] != "paper",
                                                             p.name.split(".")[1] != "capture", p.name)):
            tag = path.name.split(".")[1]
            for r in load(path):
                if tag in LABELS:  # the capture law with options (see the meta's note)
                    r["law"] = LABELS[tag]
                elif tag != r["law"]:
                    r["law"] = f"{r['law']}*"  # an older law commit, kept for comparison (see the meta)
                rows.append(r)
            meta = path.with_name(path.name.replace(".jsonl", ".meta"))
            if meta.exists():
                metas.append(f"[{path.name}]\n" + meta.read_text().strip())
        if not rows:
            continue
        digests = {r["starts_digest"] for r in rows}
        print(f"### {scenario}\n")
        print("```\n" + _table(rows) + "\n```\n")
        print(f"Same starts for every row: {'yes' if len(digests) == 1 else 'NO'} (digest {', '.join(sorted(digests))}); "
              f"q* = {rows[0]['q_optimum']:.4f}; CPU s per row: "
              + ", ".join(f"{r['law']} {r['cpu_time_s']:.0f}" for r in rows) + ".\n")
        print("<details><summary>provenance</summary>\n\n```\n" + "\n\n".join(metas) + "\n```\n</details>\n")
        for r in rows:
            q = r["q_ratio"]
            summary.append(
                f"| {scenario} | `{r['law']}` | {r['trials']} | {r['capture_rate']:.4f} | "
                f"{r['all_attached_trials']} | {r['collisions']} | {r['min_pair_clearance']:.3f} "
                f"({r['spacing_floor_m']:.3f}) | {_q(r.get('time_to_grasp_over_bound'), '.2f')} | "
                f"{_q(q)}, {q['min']:.3f} |")
    print("\n".join(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
