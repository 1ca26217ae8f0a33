"""Draw docs/figures/architecture.png: the data flow of vcpm, one box per object, one module per arrow.

    python docs/figures/make_architecture.py [-o docs/figures/architecture.png]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch  # noqa: E402

#: (object, what it holds, layer) in the order the data flows
NODES = [
    ("scene", "geometry, phases,\norientations", "rve"),
    ("model", "particles, bonds,\ncalibrated springs", "lattice"),
    ("state", "displacements,\nbroken bonds", "lattice"),
    ("solver result", "Homogenization,\nFractureResult", "solvers"),
    ("record", "one flat dict,\nSI units in the keys", "solvers"),
    ("store", "Parquet, one\nfile per case", "studies"),
    ("report", "HTML / markdown,\nfigures, tables", "studies"),
]
#: the module that turns each object into the next
ARROWS = [
    "rve.* constructors\n-> lattice.discretize",
    "lattice.state",
    "solvers.homogenize /\nsolvers.fracture",
    "Homogenization.to_record /\nFractureResult.to_record",
    "studies.store",
    "studies.report",
]
STEP, WIDTH = 2.1, 1.4  # box pitch and width (data units)
COLOURS = {"rve": "#d8e8f8", "lattice": "#dff2dc", "solvers": "#fbe8cf", "studies": "#eadcf5"}


def draw(out: Path) -> None:
    fig, ax = plt.subplots(figsize=(13, 4.2))
    ax.set_xlim(-0.2, STEP * len(NODES) - 0.4)
    ax.set_ylim(-1.9, 1.5)
    ax.axis("off")
    for i, (name, body, layer) in enumerate(NODES):
        x = STEP * i
        ax.add_patch(FancyBboxPatch((x, -0.55), WIDTH, 1.1, boxstyle="round,pad=0.05",
                                    facecolor=COLOURS[layer], edgecolor="0.3"))
        ax.text(x + WIDTH / 2, 0.22, name, ha="center", va="center", fontsize=11, weight="bold")
        ax.text(x + WIDTH / 2, -0.2, body, ha="center", va="center", fontsize=8)
        ax.text(x + WIDTH / 2, 0.85, layer, ha="center", va="center", fontsize=9, style="italic", color="0.35")
    for i, label in enumerate(ARROWS):
        x0, x1 = STEP * i + WIDTH + 0.08, STEP * (i + 1) - 0.08
        ax.add_patch(FancyArrowPatch((x0, 0), (x1, 0), arrowstyle="-|>", mutation_scale=14, color="0.2"))
        y = -1.0 if i % 2 == 0 else -1.55
        ax.annotate(label, xy=((x0 + x1) / 2, -0.05), xytext=((x0 + x1) / 2, y), ha="center", va="center",
                    fontsize=8, family="monospace",
                    arrowprops={"arrowstyle": "-", "color": "0.6", "lw": 0.8})
    ax.set_title("vcpm data flow: each layer imports only the ones to its left", fontsize=11)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", type=Path, default=Path(__file__).with_name("architecture.png"))
    draw(ap.parse_args(argv).out)


if __name__ == "__main__":
    main()
