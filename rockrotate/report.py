"""Figures (matplotlib, Agg) and the self-contained ``report.html`` of an experiment.

Every plot function takes ``ax=None`` (a new Agg figure is made) and returns the axes.
Figures are built on :class:`matplotlib.figure.Figure` directly, never through pyplot, so
nothing depends on a display or on global figure state.
"""
from __future__ import annotations

import base64
import html
import io
import json
from typing import Any, Iterable, Mapping

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from . import theory
from .series import SIDES, TRIALS, check_table, t_quantile

TRIAL_COLOURS = {"rock_rotate": "#1f77b4", "control": "#d62728"}
SIDE_STYLES = {"left": "-", "right": "--"}
MAX_PROBLEMS_SHOWN = 25  # report.html lists this many problems; verdict.json has all
VERDICT_COLOURS = {"mixed": "#2ca02c", "segregated": "#d62728", "boundary": "#ff7f0e",
                   "inconclusive": "#7f7f7f"}


def new_axes(*, figsize=(7.0, 4.0), dpi=110):
    """A fresh Agg figure with one axes."""
    figure = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(figure)
    return figure.add_subplot()


def plot_series(table: pd.DataFrame, *, verdict: Any = None, ax=None, title: str | None = None):
    """I_s against step, rock_rotate then control, left solid and right dashed (Figs. 2-4).

    Parameters
    ----------
    table : DataFrame
        Per-image table (trial, side, step, intensity_of_segregation).
    verdict : Verdict, optional
        When given, each plateau is drawn as a thick segment over its window with its
        confidence band, and the verdict goes into the title.
    ax : matplotlib Axes, optional
    title : str, optional

    Returns
    -------
    Axes
    """
    ax = ax if ax is not None else new_axes()
    table = check_table(table)
    offset = 0
    spans = {}
    for trial in TRIALS:
        rows = table[table["trial"] == trial]
        if rows.empty:
            continue
        first = int(rows["step"].min())
        spans[trial] = (offset, offset + int(rows["step"].max()) - first)
        for side in SIDES:
            part = rows[rows["side"] == side]
            if part.empty:
                continue
            x = part["step"].to_numpy() - first + offset
            ax.plot(x, part["intensity_of_segregation"], SIDE_STYLES[side], marker="o",
                    markersize=3, color=TRIAL_COLOURS[trial], label=f"{trial} {side}")
            plateau = _plateau(verdict, trial, side)
            if plateau is not None:
                x0 = plateau["start_step"] - first + offset
                x1 = x0 + plateau["steps"] - 1
                dof = plateau["dof"] if plateau["dof"] is not None else float("inf")
                half = t_quantile(0.975, dof) * plateau["uncertainty"]
                ax.fill_between([x0, x1], plateau["mean"] - half, plateau["mean"] + half,
                                color=TRIAL_COLOURS[trial], alpha=0.15, linewidth=0)
                ax.plot([x0, x1], [plateau["mean"]] * 2, SIDE_STYLES[side], linewidth=3,
                        color=TRIAL_COLOURS[trial], alpha=0.6)
        offset = spans[trial][1] + 1
    if "control" in spans and "rock_rotate" in spans:
        ax.axvline(spans["control"][0] - 0.5, color="0.4", linewidth=1, linestyle=":")
        ax.text(spans["control"][0] - 0.3, 0.98, "control starts",
                transform=ax.get_xaxis_transform(), va="top", ha="left", fontsize=8,
                color="0.3")
    ax.set_xlabel("step (rock number; control after rock-and-rotate)")
    ax.set_ylabel("intensity of segregation $I_s$")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2, loc="lower right")
    name = getattr(verdict, "verdict", None)
    ax.set_title(title or (f"verdict: {name}" if name else "I_s per step"),
                 color=VERDICT_COLOURS.get(name, "black"))
    return ax


def _plateau(verdict, trial, side) -> dict | None:
    if verdict is None:
        return None
    plateaus = verdict.to_dict()["plateaus"] if hasattr(verdict, "to_dict") else verdict
    return plateaus.get(trial, {}).get(side)


def plot_overlay(image: np.ndarray, *, ax=None, title: str | None = None):
    """Show one overlay (uint8 RGB) with its caption; returns the axes."""
    ax = ax if ax is not None else new_axes(figsize=(7.0, 2.0))
    ax.imshow(np.asarray(image), interpolation="nearest")
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)
    return ax


def plot_phase_diagram(summary: pd.DataFrame, *, fit: Any = None, ax=None,
                       beta: float = theory.PAPER_BETA, alpha: float = theory.PAPER_ALPHA,
                       concentration: float | None = None):
    """Fig. 5a: tube aspect ratio L/H against size ratio d_bar with the Eq. 16 boundary.

    Filled circles are mixed, open circles segregated, orange diamonds boundary, grey crosses
    inconclusive. The solid curve is Eq. 16 at f/f_c = 1 with the paper's beta, alpha; the
    dashed curve (and shaded band: its K interval) is the fit, when given. Below a curve the
    tube mixes, above it segregates.

    Parameters
    ----------
    summary : DataFrame
        Columns small_mm, large_mm (or size_ratio), length_cm, height_cm, verdict,
        concentration.
    fit : FitResult, optional
    ax : Axes, optional
    beta, alpha : float
        Constants of the reference curve [-].
    concentration : float, optional
        c of the curves [-]; default the most common concentration in ``summary``.
    """
    ax = ax if ax is not None else new_axes(figsize=(6.5, 4.8))
    frame = summary.copy()
    if "size_ratio" not in frame or frame["size_ratio"].isna().any():
        frame["size_ratio"] = frame["small_mm"] / frame["large_mm"]
    frame["aspect"] = frame["length_cm"] / frame["height_cm"]
    c = float(concentration if concentration is not None
              else frame["concentration"].mode().iloc[0])
    styles = {"mixed": dict(marker="o", s=60, facecolors="black", edgecolors="black"),
              "segregated": dict(marker="o", s=60, facecolors="none", edgecolors="black"),
              "boundary": dict(marker="D", s=70, facecolors="#ff7f0e", edgecolors="black"),
              "inconclusive": dict(marker="x", s=50, c="0.5")}
    for verdict, style in styles.items():
        rows = frame[frame["verdict"] == verdict]
        if not rows.empty:
            ax.scatter(rows["size_ratio"], rows["aspect"], label=f"{verdict} ({len(rows)})",
                       zorder=3, **style)
    d = np.linspace(0.3, 0.95, 200)
    ax.plot(d, theory.boundary_aspect_ratio(d, c, beta, alpha), "-", color="#1f77b4",
            label=f"Eq. 16, paper beta={beta:g}, alpha={alpha:g} (K={beta + (1 - c) * alpha:g})")
    if fit is not None:
        k = float(fit.k_at(c))
        ax.plot(d, theory.boundary_aspect_ratio(d, c, k, 0.0), "--", color="#2ca02c",
                label=f"Eq. 16, fitted K={k:.3g}")
        lo, hi = fit.K_interval if fit.beta is None else (None, None)
        if lo is not None and hi is not None:
            ax.fill_between(d, theory.boundary_aspect_ratio(d, c, hi, 0.0),
                            theory.boundary_aspect_ratio(d, c, lo, 0.0), color="#2ca02c",
                            alpha=0.12, label=f"K interval [{lo:.3g}, {hi:.3g}]")
    top = max(float(frame["aspect"].max()) * 1.6, 10.0)
    ax.set_ylim(0, top)
    ax.set_xlim(0.3, 0.95)
    ax.set_xlabel(r"size ratio $\bar d = d_1/d_2$")
    ax.set_ylabel("tube aspect ratio $L/H$")
    ax.set_title(f"mixed / segregated boundary, c = {c:g} (mixes below a curve)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    return ax


def figure_png(ax_or_figure, *, dpi: int = 110) -> bytes:
    """PNG bytes of the figure holding ``ax_or_figure``."""
    figure = getattr(ax_or_figure, "figure", ax_or_figure)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def _img(png: bytes, alt: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _table(rows: Iterable[Iterable[Any]], header: Iterable[str]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(v))}</td>" for v in row) + "</tr>"
                   for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _fmt(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1100px;
margin:24px auto;padding:0 16px;color:#222;line-height:1.45}
h1{font-size:1.6em;margin-bottom:0.2em} h2{font-size:1.2em;margin-top:1.6em;
border-bottom:1px solid #ddd} img{max-width:100%;height:auto;display:block;margin:8px 0}
table{border-collapse:collapse;margin:8px 0;font-size:0.9em} td,th{border:1px solid #ccc;
padding:3px 8px;text-align:left} th{background:#f3f3f3}
.verdict{display:inline-block;padding:6px 14px;border-radius:6px;color:white;font-weight:bold;
font-size:1.3em} li{margin:4px 0} .muted{color:#666;font-size:0.9em}
"""


def _theory_line(metadata: Mapping[str, Any]) -> str:
    ratio = metadata.get("f_over_fc")
    if ratio is None:
        return str(metadata.get("theory_note", "theory not evaluated"))
    return (f"theory (Eq. 16, beta = {metadata.get('beta')}, alpha = {metadata.get('alpha')}): "
            f"f/f_c = {ratio:.3g}, predicted {metadata.get('predicted')}; boundary at "
            f"L = {metadata.get('boundary_length_cm', float('nan')):.4g} cm for this size ratio")


def render_report_html(*, title: str, verdict: Mapping[str, Any], metadata: Mapping[str, Any],
                       figures: Mapping[str, bytes], overlays: Iterable[tuple[str, bytes]] = (),
                       problems: Iterable[str] = ()) -> str:
    """A self-contained HTML report: every figure is embedded as a base64 PNG.

    Parameters
    ----------
    title : str
    verdict : mapping
        ``Verdict.to_dict()`` (verdict, reasons, plateaus, decisions).
    metadata : mapping
        Experiment metadata and theory values (shown as a table).
    figures : mapping of str to bytes
        Caption -> PNG bytes, shown in order.
    overlays : iterable of (caption, PNG bytes)
    problems : iterable of str
        Files or series that could not be used.
    """
    name = verdict.get("verdict", "inconclusive")
    colour = VERDICT_COLOURS.get(name, "#444")
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>{html.escape(title)}</title><style>{CSS}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>",
             f"<p><span class='verdict' style='background:{colour}'>{html.escape(name)}</span>"
             f" &nbsp; {html.escape(_theory_line(metadata))}</p>",
             "<h2>Why</h2><ul>" + "".join(f"<li>{html.escape(r)}</li>"
                                         for r in verdict.get("reasons", [])) + "</ul>"]
    problems = list(problems)
    if problems:
        shown = problems[:MAX_PROBLEMS_SHOWN]
        more = (f"<li>... and {len(problems) - len(shown)} more (all in verdict.json)</li>"
                if len(problems) > len(shown) else "")
        parts.append(f"<h2>Problems ({len(problems)})</h2><ul>"
                     + "".join(f"<li>{html.escape(p)}</li>" for p in shown) + more + "</ul>")
    for caption, png in figures.items():
        parts.append(f"<h2>{html.escape(caption)}</h2>{_img(png, caption)}")
    plateau_rows = [(trial, side, p["mean"], p["uncertainty"], p["start_step"], p["steps"],
                     p["autocorrelation"], p["effective_steps"])
                    for trial, sides in verdict.get("plateaus", {}).items()
                    for side, p in sides.items()]
    parts.append("<h2>Plateaus</h2>" + _table(plateau_rows, (
        "trial", "side", "plateau I_s", "std. error", "from step", "steps", "lag-1 corr.",
        "effective steps")))
    decision_rows = [(d["name"], d["quantity"], d["estimate"], d["statistic"],
                      f"[{d['statistic_interval'][0]:.3g}, {d['statistic_interval'][1]:.3g}]",
                      d["threshold"], d["rule"], "yes" if d["passed"] else "no")
                     for d in verdict.get("decisions", [])]
    parts.append("<h2>Decisions</h2><p class='muted'>statistic = estimate / control plateau "
                 f"(reference {_fmt(verdict.get('reference'))}); intervals at "
                 f"{100 * verdict.get('rules', {}).get('confidence', 0.99):.0f}% confidence "
                 f"(the segregated test: "
                 f"{100 * verdict.get('rules', {}).get('equivalence_confidence', 0.95):.0f}%)"
                 "</p>"
                 + _table(decision_rows, ("decision", "quantity", "estimate", "statistic",
                                          "interval", "threshold", "rule", "holds")))
    overlays = list(overlays)
    if overlays:
        parts.append("<h2>Overlays</h2><p class='muted'>segmented colours and the I_s grid on "
                     "a few photographs</p>")
        parts.extend(f"<p class='muted'>{html.escape(c)}</p>{_img(png, c)}" for c, png in overlays)
    parts.append("<h2>Experiment and theory</h2>"
                 + _table([(k, v if not isinstance(v, (dict, list)) else json.dumps(v))
                           for k, v in metadata.items()], ("quantity", "value")))
    parts.append("</body></html>")
    return "\n".join(parts)
