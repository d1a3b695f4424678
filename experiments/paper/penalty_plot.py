"""Fig. 7 of the paper: window penalty of each coding against the number of rays N.

``python -m experiments.paper.penalty_plot --out DIR`` writes ``DIR/penalty.png`` and
``DIR/penalty.csv``. Solid lines use whole bit planes (integer exponents), dashed lines the
paper's real-valued formulas; which exponents are reconstructed is printed on the figure and
documented in :mod:`sim.patterns.penalty`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from experiments.evaluation.visualize import write_figure
from sim.io import atomic_write_text
from sim.patterns.penalty import CODINGS, LABELS, exponents, penalty

__all__ = ["main", "penalty_table", "write_penalty_plot"]

NOTE = (
    "Stated: Gray p_t^log2 N; XOR p_s^3; separators p_s^4.\n"
    "Reconstructed: XOR/separator temporal log2 k, k^2 = N;\n"
    "NB/SNB p_s^2 p_t^log2 k, k = (1 + sqrt(1 + 4N)) / 2."
)


def penalty_table(n_max: int = 1024, *, p_s: float = 1.1, p_t: float = 1.1) -> dict:
    """Penalties for N = 2..n_max: dict of column name -> 1-D array (``N`` first)."""
    if isinstance(n_max, bool) or not isinstance(n_max, (int, np.integer)) or n_max < 2:
        raise ValueError(f"n_max must be an integer >= 2, got {n_max!r}")
    rays = np.arange(2, int(n_max) + 1, dtype=np.float64)
    table = {"N": rays.astype(np.int64)}
    for coding in CODINGS:
        w_x, _, w_t = exponents(coding, rays)
        table[f"{coding}_wx"] = w_x
        table[f"{coding}_wt"] = w_t
        table[f"{coding}_penalty"] = penalty(coding, rays, p_x=p_s, p_t=p_t)
        table[f"{coding}_penalty_continuous"] = penalty(coding, rays, p_x=p_s, p_t=p_t,
                                                        continuous=True)
    return table


def _csv(table: dict) -> str:
    names = list(table)
    lines = [",".join(names)]
    for i in range(len(table["N"])):
        cells = []
        for name in names:
            v = table[name][i]
            cells.append(str(int(v)) if name == "N" or name.endswith(("_wx", "_wt"))
                         else f"{v:.6f}")
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def write_penalty_plot(
    out_dir, *, n_max: int = 1024, p_s: float = 1.1, p_t: float = 1.1, dpi: int = 120
) -> dict:
    """Write ``penalty.png`` and ``penalty.csv`` into ``out_dir``.

    Returns
    -------
    dict
        ``{"png": Path, "csv": Path}``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for name, p in (("p_s", p_s), ("p_t", p_t)):
        if not np.isfinite(p) or p <= 0:
            raise ValueError(f"{name} must be a positive number (e.g. 1.1), got {p!r}")
    out = Path(out_dir)
    table = penalty_table(n_max, p_s=p_s, p_t=p_t)
    rays = table["N"]
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    colours = {"gray": "tab:blue", "debruijn-separator": "tab:orange", "xor": "tab:green",
               "nb": "tab:red"}
    for coding in CODINGS:
        c = colours[coding]
        ax.step(rays, table[f"{coding}_penalty"], where="post", color=c, lw=1.8,
                label=LABELS[coding])
        ax.plot(rays, table[f"{coding}_penalty_continuous"], color=c, lw=0.9, ls="--")
    ax.set_xscale("log", base=2)
    ax.set_xlim(2, rays[-1])
    ax.set_xlabel("number of rays N (entire sequence length)")
    ax.set_ylabel(r"penalty $p_s^{w_x}\,p_t^{w_t}$")
    ax.set_title(f"Window penalty of stripe codings (Lim 2009, Fig. 7), "
                 f"$p_s$={p_s:g}, $p_t$={p_t:g}, n=2")
    ax.grid(True, which="both", alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    handles.append(plt.Line2D([], [], color="k", lw=0.9, ls="--"))
    labels.append("real-valued exponents")
    ax.legend(handles, labels, loc="upper left", fontsize=8)
    ax.text(0.98, 0.02, NOTE, transform=ax.transAxes, ha="right", va="bottom", fontsize=7,
            bbox={"boxstyle": "round", "fc": "white", "ec": "0.7"})
    fig.tight_layout()
    png = write_figure(fig, out / "penalty.png", dpi=dpi)
    csv = atomic_write_text(out / "penalty.csv", _csv(table))
    return {"png": png, "csv": csv}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--n-max", type=int, default=1024, help="largest N (default 1024)")
    parser.add_argument("--p-s", type=float, default=1.1, help="spatial penalty (default 1.1)")
    parser.add_argument("--p-t", type=float, default=1.1, help="temporal penalty (default 1.1)")
    args = parser.parse_args(argv)
    try:
        paths = write_penalty_plot(args.out, n_max=args.n_max, p_s=args.p_s, p_t=args.p_t)
    except ValueError as exc:
        print(f"penalty_plot: error: {exc}", file=sys.stderr)
        return 2
    for p in paths.values():
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
