"""The campaign report: summary table (terminal, summary.csv, summary.md) and a self-contained report.html.

report.html holds everything inline (PNG plots as data URIs, CSS, no scripts): the summary table, each
rate against each swept key with its 95 % interval, the empirical CDF of min clearance per group, the
worst flights with the command that re-flies each, the errors, and where and how the campaign ran.
"""

from __future__ import annotations

import base64
import csv
import io
import shlex
from collections import Counter
from collections.abc import Sequence
from html import escape
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from quadcbf.atomic_files import write_text_atomic
from quadcbf.campaigns import results
from quadcbf.campaigns.spec import CONDITION_KEY
from quadcbf.campaigns.statistics import summarize
from quadcbf.reporting.html_report import CSS
from quadcbf.reporting.plots import figure_image, new_figure
from quadcbf.reporting.tables import Column, Table, _markdown_table, _terminal_table, csv_cell, formatted_rows

WORST_FLIGHTS = 10
MAX_SERIES = 8
MAX_CDF_GROUPS = 12
RATES = (("collision", "collision rate"), ("obstacle_collision", "obstacle collision"),
         ("ground_collision", "ground collision"), ("goal", "goal reached (< 0.3 m)"),
         ("rotor_collision", "rotor collision"))


class Report(NamedTuple):
    summary: list[dict[str, Any]]
    text: str
    paths: dict[str, Path]


def _value_text(value: Any) -> str:
    return "-" if value is None else str(value)


def percent_text(fraction: float) -> str:
    """A fraction as a percentage with one decimal, or as many more as it takes (up to 4) for a rate that is not
    0 or 1 not to read as 0.0 or 100.0: one collision in 2,500 flights is 0.04, never 0.0."""
    p = 100.0 * fraction
    decimals = 1
    while decimals < 4 and ((p > 0.0 and round(p, decimals) == 0.0) or (p < 100.0 and round(p, decimals) == 100.0)):
        decimals += 1
    return f"{p:.{decimals}f}"


def _rate_cell(prefix: str) -> Column:
    def value(s: dict) -> str | None:
        if s.get(f"{prefix}_rate") is None:
            return None
        return (f"{percent_text(s[f'{prefix}_rate'])} [{percent_text(s[f'{prefix}_ci_low'])}, "
                f"{percent_text(s[f'{prefix}_ci_high'])}]")
    return Column(f"{prefix.replace('_', ' ')} % [95 % CI]", value)


def summary_table(summary: Sequence[dict[str, Any]], sweep_keys: Sequence[str]) -> Table:
    """The summary for people: one column per swept key, the main statistics rounded."""
    columns = [Column(k, lambda s, k=k: _value_text(s.get(k))) for k in sweep_keys] or [
        Column("group", lambda s: "all")]
    columns += [Column("n", lambda s: s["n"]), _rate_cell("collision"), _rate_cell("goal")]
    present = set().union(*(s.keys() for s in summary)) if summary else set()
    for prefix in ("obstacle_collision", "ground_collision", "rotor_collision"):
        if f"{prefix}_rate" in present:
            columns.append(_rate_cell(prefix))
    for name, label, stats in (("min_clearance_m", "clearance", ("min", "p5", "p50")),
                               ("min_rotor_clearance_m", "rotor clearance", ("min", "p5")),
                               ("min_ground_clearance_m", "ground clearance", ("min",))):
        if f"{name}_min" in present:  # summary.csv has all three of each
            columns += [Column(f"{label} {stat} (m)", lambda s, key=f"{name}_{stat}": s.get(key), "{:.3f}")
                        for stat in stats]
    for key, header, fmt in (("max_tilt_deg_max", "max tilt (deg)", "{:.1f}"),
                             ("flipped_flights", "flights > 90 deg", "{}"),
                             ("filter_time_us_p50", "filter p50 (us)", "{:.2f}"),
                             ("filter_time_us_p99", "filter p99 (us)", "{:.2f}"),
                             ("infeasible_flights", "infeasible-step flights", "{}"),
                             ("errors", "errors", "{}")):
        if key in present:
            columns.append(Column(header, lambda s, k=key: s.get(k), fmt))
    rows = [tuple(c.value(s) for c in columns) for s in summary]
    return Table("summary", "Campaign summary", tuple(columns), rows)


def summary_csv(summary: Sequence[dict[str, Any]]) -> str:
    """Every statistic of every group, lossless (statistics.py names the columns)."""
    headers: list[str] = []
    for s in summary:
        headers += [k for k in s if k not in headers]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(headers)
    writer.writerows([csv_cell(s.get(h)) if not isinstance(s.get(h), list) else str(s.get(h)) for h in headers]
                     for s in summary)
    return buf.getvalue()


def _png(fig) -> str:
    buf = io.BytesIO()
    figure_image(fig).save(buf, format="PNG")
    fig.clear()
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def figure_rates(summary: Sequence[dict[str, Any]], key: str, sweep_keys: Sequence[str]) -> Any:
    """Each rate against ``key``, one series per combination of the other swept keys, with 95 % intervals."""
    rates = [(p, label) for p, label in RATES if any(s.get(f"{p}_rate") is not None for s in summary)]
    fig, axes = new_figure((6.4, 2.4 * len(rates) + 0.6), rows=len(rates))
    others = [k for k in sweep_keys if k != key]
    values = list(dict.fromkeys(repr(s[key]) for s in summary))
    raw = {repr(s[key]): s[key] for s in summary}
    numeric = _numeric(list(raw.values()))
    x_of = {v: (raw[v] if numeric else i) for i, v in enumerate(values)}
    series: dict[str, list[dict]] = {}
    for s in summary:
        series.setdefault(", ".join(f"{k} = {s[k]}" for k in others) or "all", []).append(s)
    for ax, (prefix, label) in zip(axes, rates, strict=True):
        for i, (name, members) in enumerate(list(series.items())[:MAX_SERIES]):
            pts = [(x_of[repr(m[key])], m[f"{prefix}_rate"], m[f"{prefix}_ci_low"], m[f"{prefix}_ci_high"])
                   for m in members if m.get(f"{prefix}_rate") is not None]
            if not pts:
                continue
            x, y, lo, hi = (np.array(c, dtype=float) for c in zip(*pts, strict=True))
            offset = 0.0 if numeric else (i - (min(len(series), MAX_SERIES) - 1) / 2) * 0.08
            ax.errorbar(x + offset, 100 * y, yerr=[100 * (y - lo), 100 * (hi - y)], marker="o", capsize=3,
                        linewidth=1.2, linestyle="-" if numeric else "none", label=name)
        ax.set_ylabel(f"{label} (%)", fontsize=8)
        ax.set_ylim(-3, 103)
    if not numeric:
        axes[-1].set_xticks(range(len(values)), [str(raw[v]) for v in values])
    axes[-1].set_xlabel(key)
    axes[0].set_title(f"Rates against {key} (95 % Wilson intervals)", fontsize=10)
    if len(series) > 1:
        axes[0].legend(fontsize=7, framealpha=0.85)
    fig.subplots_adjust(left=0.12, right=0.97, top=0.9, bottom=0.14 if len(rates) == 1 else 0.09, hspace=0.15)
    return fig


def _group_label(s: dict[str, Any], sweep_keys: Sequence[str]) -> str:
    return ", ".join(f"{k} = {s[k]}" for k in sweep_keys) or "all flights"


def figure_clearance_cdf(rows: Sequence[dict[str, Any]], summary: Sequence[dict[str, Any]],
                         sweep_keys: Sequence[str]) -> Any:
    """The empirical CDF of min_clearance_m per group (the first MAX_CDF_GROUPS groups)."""
    fig, (ax,) = new_figure((6.4, 4.0))
    for s in summary[:MAX_CDF_GROUPS]:
        values = np.sort([r["min_clearance_m"] for r in rows if r["grid_point"] == s["grid_point"]
                          and r.get("status") == "ok" and r.get("min_clearance_m") is not None])
        if values.size:
            ax.step(values, np.arange(1, values.size + 1) / values.size, where="post",
                    label=_group_label(s, sweep_keys), linewidth=1.2)
    ax.axvline(0.0, color="0.3", linestyle="--", linewidth=0.9, label="contact (clearance 0)")
    ax.set_xlabel("min clearance of a flight (m)")
    ax.set_ylabel("fraction of flights")
    ax.set_title("Empirical CDF of min clearance per group", fontsize=10)
    ax.legend(fontsize=7, framealpha=0.85)
    return fig


def worst_flights(rows: Sequence[dict[str, Any]], count: int = WORST_FLIGHTS) -> list[dict[str, Any]]:
    """The flights with the lowest min clearance (status ok), lowest first."""
    flown = [r for r in rows if r.get("status") == "ok" and r.get("min_clearance_m") is not None]
    return sorted(flown, key=lambda r: (r["min_clearance_m"], r["flight"]))[:count]


def replay_command(out_dir: Path, flight: int) -> str:
    return f"quadcbf campaign {shlex.quote(str(out_dir))} --replay {flight} --plots"


def _html_table(table: Table) -> str:
    head = "".join(f"<th>{escape(h)}</th>" for h in table.headers)
    body = "".join("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in row) + "</tr>" for row in formatted_rows(table))
    return f'<table class="data"><tr>{head}</tr>{body}</table>'


def render_html(out_dir: Path, record: dict[str, Any], summary: Sequence[dict[str, Any]],
                rows: Sequence[dict[str, Any]], sweep_keys: Sequence[str]) -> str:
    """The report page (module docstring)."""
    name = record.get("name", "campaign")
    runs = record.get("runs") or [{}]
    prov = runs[-1].get("provenance", {})
    git = prov.get("git") or {}
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{escape(name)}</title>"
             f"<style>{CSS}</style></head><body><h1>Campaign {escape(name)}</h1>",
             f"<p class='sub'>{escape(record.get('description') or '')}</p>",
             f"<p>{len(rows):,} of {record.get('n_flights', len(rows)):,} flights ({record.get('n_grid')} grid "
             f"points x {record.get('n_fields')} fields x {record.get('replicates')} replicates), status "
             f"{escape(str(record.get('status')))}; spec fingerprint "
             f"<code>{escape(str(record.get('fingerprint'))[:16])}</code>.</p>",
             "<h2>Summary</h2>", _html_table(summary_table(summary, sweep_keys)),
             "<p>Rates over the flights with status ok (n), with 95 % Wilson score intervals; the goal is reached when "
             "the final position error is below 0.3 m; percentiles by linear interpolation; filter times are the "
             "medians over the flights of each flight's p50 and p99.</p>"]
    if summary:
        parts.append("<h2>Rates against each swept key</h2>")
        for key in sweep_keys:
            parts.append(f"<figure><img src='{_png(figure_rates(summary, key, sweep_keys))}' "
                         f"alt='rates against {escape(key)}' style='max-width:760px'></figure>")
        if any(r.get("min_clearance_m") is not None for r in rows):
            parts.append("<h2>Min clearance</h2><figure><img src='"
                         f"{_png(figure_clearance_cdf(rows, summary, sweep_keys))}' alt='clearance CDF' "
                         "style='max-width:760px'></figure>")
    worst = worst_flights(rows)
    if worst:
        parts.append("<h2>Worst flights</h2><table class='data'><tr><th>flight</th><th>group</th><th>field</th>"
                     "<th>replicate</th><th>min clearance (m)</th><th>collision</th><th>re-fly</th></tr>")
        for r in worst:
            group = _group_label(r, sweep_keys)
            parts.append(f"<tr><td>{r['flight']}</td><td>{escape(group)}</td><td>{r['field']}</td>"
                         f"<td>{r['replicate']}</td><td>{r['min_clearance_m']:.3f}</td>"
                         f"<td>{'yes' if r.get('collision') else 'no'}</td>"
                         f"<td><code>{escape(replay_command(out_dir, r['flight']))}</code></td></tr>")
        parts.append("</table>")
    errors = Counter(r["error"] for r in rows if r.get("status") != "ok")
    if errors:
        parts.append("<h2>Errors</h2><table class='data'><tr><th>flights</th><th>error</th></tr>")
        parts += [f"<tr><td>{n}</td><td>{escape(str(e))}</td></tr>" for e, n in errors.most_common(20)]
        parts.append("</table>")
    versions = ", ".join(f"{k} {v}" for k, v in (prov.get("versions") or {}).items() if v)
    machine = prov.get("machine") or {}
    parts.append(f"<h2>Provenance</h2><p>{escape(versions)}; Python {escape(str(prov.get('python')))}; git "
                 f"{escape(str(git.get('commit', '-')))}{' (modified)' if git.get('dirty') else ''}; "
                 f"{escape(str(machine.get('cpu')))}, {machine.get('cores')} cores; {escape(str(prov.get('date')))}; "
                 f"<code>{escape(str(prov.get('command')))}</code>. Every run of this folder is in campaign.json.</p>")
    parts.append("</body></html>\n")
    return "".join(parts)


def sweep_keys_of(record: dict[str, Any]) -> list[str]:
    spec = record.get("spec") or {}
    return ([CONDITION_KEY] if spec.get("conditions") else []) + list(spec.get("sweep", {}))


def campaign_report(out_dir: Path) -> Report:
    """Summarise DIR's flights: write summary.csv, summary.md and report.html; return the terminal text."""
    out_dir = Path(out_dir)
    record = results.read_record(out_dir) or {}
    table = results.read_flights(out_dir)
    keys = [k for k in sweep_keys_of(record) if k in table.column_names]
    summary = summarize(table, keys)
    rows = table.to_pylist()
    view = summary_table(summary, keys)
    header = (f"campaign {record.get('name', out_dir.name)}: {len(rows):,} of {record.get('n_flights', len(rows)):,} "
              f"flights, {sum(r['status'] != 'ok' for r in rows)} errors")
    text = f"{header}\n{_terminal_table(view)}\n"
    paths = {"summary.csv": write_text_atomic(out_dir / "summary.csv", summary_csv(summary)),
             "summary.md": write_text_atomic(out_dir / "summary.md", f"{header}\n\n{_markdown_table(view)}\n"),
             "report.html": write_text_atomic(out_dir / "report.html", render_html(out_dir, record, summary, rows,
                                                                                   keys))}
    return Report(summary, text, paths)
