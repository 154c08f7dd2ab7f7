"""Outputs of `vkbd score`: the CSV/JSON table and one self-contained HTML page (figures embedded).

All renderers return text; nothing here touches the file system, so the CLI can build every output
before writing any of them.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
import platform
from dataclasses import asdict
from datetime import datetime, timezone

from vkbd.score.core import ScoreResult, fmt

DERIVED_MARK = "†"
DERIVED_NOTE = ("† derived, not published: the paper gives the users' means and its model's z-scores; "
                "std = (model − mean) / z (eq. 7 solved for std). Percentiles against a reference assume "
                "a normal distribution of participant means (also derived).")

CSV_COLUMNS = ["condition", "metric", "label", "users_source", "users_mean", "users_std", "users_std_derived",
               "n_participants", "model_mean", "model_ci_low", "model_ci_high", "n_model_phrases", "z",
               "percentile", "percentile_method", "more_typical_than_pct", "note"]


def versions() -> dict[str, str]:
    import matplotlib
    import numpy
    import pandas

    import vkbd

    return {"vkbd": vkbd.__version__, "python": platform.python_version(), "numpy": numpy.__version__,
            "pandas": pandas.__version__, "matplotlib": matplotlib.__version__}


def to_csv(result: ScoreResult) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in result.rows:
        d = r.to_dict()
        w.writerow({k: ("" if d[k] is None else d[k]) for k in CSV_COLUMNS})
    return buf.getvalue()


def to_json(result: ScoreResult) -> str:
    doc = {
        "rows": [r.to_dict() for r in result.rows],
        "inputs": [asdict(i) for i in result.inputs],
        "references": [
            {"name": ref.name, "condition": ref.condition, "table": ref.table, "description": ref.description,
             "n_participants": ref.n_participants,
             "metrics": {k: {"users_mean": m.mean, "users_std": m.std, "users_std_derived": True,
                             "users_std_range": list(m.std_range), "derivation": m.derivation,
                             "paper_model_mean": float(m.model_mean), "paper_model_z": float(m.model_z)}
                         for k, m in ref.metrics.items()}}
            for ref in result.references],
        "derived_note": DERIVED_NOTE if result.references else None,
        "warnings": result.warnings,
        "figures": {name: caption for name, (caption, _) in result.figures.items()},
        "versions": versions(),
    }
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


def table_cells(r) -> list[str]:
    """One table row as text, the same in the terminal and in the HTML page."""
    std = fmt(r.users_std) + (DERIVED_MARK if r.users_std_derived else "")
    ci = "n/a" if not math.isfinite(r.model_ci_low) else f"[{fmt(r.model_ci_low)}, {fmt(r.model_ci_high)}]"
    pct = fmt(r.percentile, 3) + (DERIVED_MARK if r.users_std_derived else "")
    z = "n/a" if not math.isfinite(r.z) else f"{r.z:+.4f}"
    return [r.condition or "(none)", r.label, r.users_source, fmt(r.users_mean), std, str(r.n_participants),
            fmt(r.model_mean), ci, str(r.n_model_phrases), z, pct]


TABLE_HEAD = ["condition", "metric", "users", "users mean", "users std", "participants", "model mean",
              "model 95 % CI (bootstrap)", "model phrases", "z-score", "percentile"]


def to_html(result: ScoreResult) -> str:
    e = html.escape
    rows_html = "\n".join(
        "<tr>" + "".join(f"<td>{e(c)}</td>" for c in table_cells(r)) + "</tr>" for r in result.rows)
    head = "".join(f"<th>{e(h)}</th>" for h in TABLE_HEAD)
    inputs_html = "\n".join(
        f"<tr><td>{e(i.role)}</td><td>{e(i.path)}</td><td><code>{e(i.sha256)}</code></td><td>{i.n_rows}</td>"
        f"<td>{e(i.form)}</td><td>{i.n_phrases}</td><td>{i.n_participants}</td>"
        f"<td>{len(i.skipped_participants)}</td><td>{i.n_unusable_phrases}</td>"
        f"<td>{e(', '.join(f'{k}←{v}' for k, v in i.mapped.items()) or '—')}</td></tr>"
        for i in result.inputs)
    refs_html = ""
    if result.references:
        items = []
        for ref in result.references:
            lis = "".join(f"<li>{e(k)}: mean {e(fmt(m.mean))} (published), std {e(fmt(m.std))}{DERIVED_MARK} "
                          f"= {e(m.derivation)}</li>" for k, m in ref.metrics.items())
            items.append(f"<h3>{e(ref.name)} — {e(ref.table)}</h3><p>{e(ref.description)}</p><ul>{lis}</ul>")
        refs_html = f"<h2>Published references</h2>{''.join(items)}<p class='derived'>{e(DERIVED_NOTE)}</p>"
    warn_html = ""
    if result.warnings:
        warn_html = "<h2>Warnings</h2><ul id='warnings'>" + "".join(f"<li>{e(w)}</li>" for w in result.warnings) + "</ul>"
    figs_html = "\n".join(
        f"<figure><img alt='{e(name)}' src='data:image/png;base64,{base64.b64encode(png).decode()}'>"
        f"<figcaption>{e(caption)}</figcaption></figure>" for name, (caption, png) in result.figures.items())
    vers = "".join(f"<tr><td>{e(k)}</td><td>{e(v)}</td></tr>" for k, v in versions().items())
    when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    derived_foot = f"<p class='derived'>{e(DERIVED_NOTE)}</p>" if any(r.users_std_derived for r in result.rows) else ""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>vkbd score</title>
<style>
body{{font-family:sans-serif;max-width:1100px;margin:1.5em auto;padding:0 1em;color:#222}}
table{{border-collapse:collapse;margin:.5em 0 1em}}td,th{{border:1px solid #bbb;padding:.25em .6em;text-align:right}}
th{{background:#eee}}td:nth-child(-n+3){{text-align:left}}figure{{margin:1em 0}}img{{max-width:100%}}
.derived{{font-size:.9em;color:#555}}code{{font-size:.85em}}
</style></head><body>
<h1>vkbd score: model against users</h1>
<p>z = (model − users' mean) / users' std (Hetzel et al. 2021, eq. 7). Users' mean and std are taken
across participants (each participant's mean first); the model's mean over its phrases, with a 95 %
percentile-bootstrap interval. Percentile: share of participants whose mean is below the model's.</p>
<table id="score-table"><thead><tr>{head}</tr></thead><tbody>
{rows_html}
</tbody></table>
{derived_foot}
{warn_html}
<h2>Figures</h2>
{figs_html}
{refs_html}
<h2>Inputs</h2>
<table id="inputs-table"><thead><tr><th>role</th><th>file</th><th>sha256</th><th>rows</th><th>form</th>
<th>usable phrases</th><th>participants</th><th>skipped participants</th><th>unusable phrases</th><th>--map</th></tr></thead>
<tbody>{inputs_html}</tbody></table>
<h2>Versions</h2><table id="versions-table">{vers}</table>
<p>{e(result.command)}</p><p>Generated {e(when)}.</p>
<script>
/* Readiness marks for headless checks: how many figures the browser decoded, how many table rows. */
window.addEventListener("load", function () {{
  var imgs = Array.prototype.slice.call(document.images);
  document.body.setAttribute("data-figures", String(imgs.length));
  document.body.setAttribute("data-figures-decoded",
    String(imgs.filter(function (i) {{ return i.complete && i.naturalWidth > 0; }}).length));
  document.body.setAttribute("data-table-rows", String(document.querySelectorAll("#score-table tbody tr").length));
}});
</script>
</body></html>
"""
