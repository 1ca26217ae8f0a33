"""Figure: polycrystal G error against 1 / cells, rotated lattices against the global lattice.

Reads the printed outputs of ``bench_polycrystal_accuracy.py`` in
``benchmarks/results/polycrystal_accuracy.md`` (rotated) and ``polycrystal_accuracy_global.md``
(global: the corrected ``dG %`` and the lattice's own ``dG uncorrected %``) and writes
``docs/figures/polycrystal_accuracy.png``:

    python benchmarks/plot_polycrystal_accuracy.py [-o docs/figures/polycrystal_accuracy.png]
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
HEAD = re.compile(r"^\s*#{2,4} (Cu|Fe|W|Al), seed (\d)", re.M)


def read(path: Path, column: str = "dG %") -> dict:
    """{(crystal, seed): {cells: value of ``column``}} from the lattice tables of one results file
    (later runs of a case override earlier ones)."""
    text = path.read_text()
    out: dict = {}
    heads = list(HEAD.finditer(text))
    for h, nxt in zip(heads, heads[1:] + [None]):
        block = text[h.end(): nxt.start() if nxt else len(text)].split("Issue 12 targets")[0]
        names = None
        rows = {}
        for line in block.splitlines():
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if cells[:2] == ["cells", "particles"]:
                names = cells
            elif names and column in names and len(cells) == len(names) and cells[0].isdigit():
                rows[int(cells[0])] = float(cells[names.index(column)])
        out.setdefault((h.group(1), int(h.group(2))), {}).update(rows)
    return out


def main(argv=None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default=str(HERE.parent / "docs" / "figures" / "polycrystal_accuracy.png"))
    args = ap.parse_args(argv)
    glob = HERE / "results" / "polycrystal_accuracy_global.md"
    data = {"rotated lattices (default)": read(HERE / "results" / "polycrystal_accuracy.md"),
            "global lattice, lattice energy (C_lattice)": read(glob, "dG uncorrected %"),
            "global lattice, boundary-corrected (homogenize)": read(glob)}
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.4), sharex=True)
    for ax, name in zip(axes, ("Cu", "Fe", "W", "Al")):
        for (label, runs), style, color in zip(data.items(), ("o-", "s--", "s-"), ("C0", "C1", "C3")):
            for seed in (0, 1, 2):
                r = runs.get((name, seed))
                if not r:
                    continue
                c = np.array(sorted(r))
                ax.plot(1.0 / c, [r[k] for k in c], style, color=color, alpha=0.8, ms=4,
                        label=label if seed == 0 else None)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.axhspan(-0.5, 0.5, color="0.9", zorder=0)
        ax.set_title(name)
        ax.set_xlabel("1 / cells")
        ax.set_xlim(0, 0.07)
    axes[0].set_ylabel("G - G_continuum [%]")
    axes[0].legend(fontsize=8, loc="lower left")
    fig.suptitle("40-grain polycrystals, 3 seeds, against the continuum limit of the same grains (grey: +-0.5 %)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(args.output, dpi=120)
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
