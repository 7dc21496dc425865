"""Gather the benchmark fragments docs/performance_*.md into docs/performance.md.

Each benchmark writes its own fragment (latest results, machine, command). This keeps the
hand-written overview at the top of docs/performance.md (everything above the marker line)
and replaces the rest with the fragments, in a fixed order.

    python benchmarks/collect_performance.py
"""

from __future__ import annotations

import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"
MARKER = "<!-- generated below by benchmarks/collect_performance.py: edit the fragments, not this part -->"
ORDER = ["refsim", "finite_size", "geodesic", "voids", "lammps", "vtk"]


def as_section(text: str) -> str:
    """Shift the fragment's headings so that its top heading is a level-2 section."""
    levels = [len(m) for m in re.findall(r"^(#+) ", text, flags=re.M)]
    shift = 2 - min(levels) if levels else 0
    return re.sub(r"^(#+) ", lambda m: "#" * (len(m.group(1)) + shift) + " ", text, flags=re.M)


def main() -> None:
    target = DOCS / "performance.md"
    head = target.read_text().split(MARKER)[0].rstrip() + "\n\n" if target.exists() else "# Performance\n\n"
    fragments = sorted(DOCS.glob("performance_*.md"), key=lambda p: (
        ORDER.index(p.stem[12:]) if p.stem[12:] in ORDER else len(ORDER), p.name))
    parts = [head + MARKER + "\n"]
    for path in fragments:
        parts.append(f"\n<!-- from {path.name} -->\n{as_section(path.read_text().strip())}\n")
    target.write_text("".join(parts))
    print(f"wrote {target} from {', '.join(p.name for p in fragments)}")


if __name__ == "__main__":
    main()
