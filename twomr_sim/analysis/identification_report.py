"""What ``twomr identify`` shows: the table of estimates and the residual figure."""

from __future__ import annotations

from ..commissioning.identified_params import ORDER


def summary_table(res) -> str:
    """Tabulate an Identification's estimates in markdown (what ``twomr identify`` prints)."""
    lines = ["| constant | estimate | 95 % interval | identified |", "|---|---|---|---|"]
    for key in ORDER:
        if key in res.estimates:
            e = res.estimates[key]
            lines.append(f"| {key} | {e.value:.4g} | [{e.ci95[0]:.4g}, {e.ci95[1]:.4g}]"
                         f" | {'yes' if e.identifiable else 'no'} |")
    lines.append(f"\nR^2 = {res.r2:.4f} over {res.rows} rows; condition number "
                 f"{res.condition:.3g}; speed resolution of the data "
                 f"{res.speed_resolution * 1e3:.2f} mm/s")
    return "\n".join(lines)


def residual_plot(res, path) -> None:
    """Residuals against fitted values, and their histogram, into ``path`` (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(res.fitted, res.residuals, ".", ms=2)
    a.axhline(0.0, color="k", lw=0.5)
    a.set_xlabel("fitted momentum change per wheel [N s]")
    a.set_ylabel("residual [N s]")
    a.set_title(f"twomr identify: R^2 = {res.r2:.4f}")
    b.hist(res.residuals, bins=50)
    b.set_xlabel("residual [N s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ["residual_plot", "summary_table"]
