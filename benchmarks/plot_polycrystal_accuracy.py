"""Figure: polycrystal G error against 1 / cells, rotated lattices against the global lattice (issue 12).

Reads the printed outputs of ``bench_polycrystal_accuracy.py`` in
``benchmarks/results/polycrystal_accuracy.md`` (rotated) and ``polycrystal_accuracy_global.md``
(global) and writes ``docs/figures/polycrystal_accuracy.png``:

    python benchmarks/plot_polycrystal_accuracy.py [-o docs/figures/polycrystal_accuracy.png]
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROW = re.compile(r"^\s*\| (\d+) \| \d+ \| [\d.]+ \| [\d.]+ \| [\d.]+ \| \d+ \| [\d.]+ \| [+-][\d.]+ \| [\d.]+ \| ([+-][\d.]+) \|",
                 re.M)
HEAD = re.compile(r"^\s*#{2,4} (Cu|Fe|W|Al), seed (\d)", re.M)


def read(path: Path) -> dict:
    """{(crystal, seed): {cells: dG %}} from one results file (later runs of a case override)."""
    text = path.read_text()
    out: dict = {}
    heads = list(HEAD.finditer(text))
    for h, nxt in zip(heads, heads[1:] + [None]):
        block = text[h.end(): nxt.start() if nxt else len(text)].split("Issue 12 targets")[0]
        rows = {int(c): float(g) for c, g in ROW.findall(block)}
        out.setdefault((h.group(1), int(h.group(2))), {}).update(rows)
    return out


def main(argv=None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default=str(HERE.parent / "docs" / "figures" / "polycrystal_accuracy.png"))
    args = ap.parse_args(argv)
    data = {"rotated lattices (default)": read(HERE / "results" / "polycrystal_accuracy.md"),
            "global lattice": read(HERE / "results" / "polycrystal_accuracy_global.md")}
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.4), sharex=True)
    for ax, name in zip(axes, ("Cu", "Fe", "W", "Al")):
        for (label, runs), style in zip(data.items(), ("o-", "s-")):
            for seed in (0, 1, 2):
                r = runs.get((name, seed))
                if not r:
                    continue
                c = np.array(sorted(r))
                ax.plot(1.0 / c, [r[k] for k in c], style, color="C0" if "rotated" in label else "C3", alpha=0.8,
                        ms=4, label=label if seed == 0 else None)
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
