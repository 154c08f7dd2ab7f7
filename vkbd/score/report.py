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
from vkbd.score.keys import headline, per_key_table, stalled_phrases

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


def design_summary(result: ScoreResult):
    """The per-key table, the stalled phrases and the headline of one result."""
    keys = per_key_table(result.model_touches, result.layout) if result.layout is not None else per_key_table(None, None)
    stalls = stalled_phrases(result.model_phrases)
    n = len(result.model_phrases) if result.model_phrases is not None else 0
    return keys, stalls, headline(result.rows, keys, len(stalls), n)


def _records(df) -> list[dict]:
    return [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}
            for row in json.loads(df.to_json(orient="records"))]


def to_json(result: ScoreResult) -> str:
    keys, stalls, head = design_summary(result)
    doc = {
        "headline": head,
        "rows": [r.to_dict() for r in result.rows],
        "layout": {"name": getattr(result.layout, "name", None), "file": result.layout_file,
                   "sha256": result.layout_sha256},
        "per_key": _records(keys),
        "stalled_phrases": _records(stalls),
        "command": result.command,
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


def _table(df, table_id: str, formats: dict[str, str]) -> str:
    e = html.escape
    head = "".join(f"<th>{e(c)}</th>" for c in df.columns)
    body = []
    for row in df.itertuples(index=False):
        cells = []
        for c, v in zip(df.columns, row):
            if isinstance(v, float):
                v = "n/a" if not math.isfinite(v) else format(v, formats.get(c, ".3g"))
            cells.append(f"<td>{e(str(v))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return (f"<div class='scroll'><table id='{table_id}'><thead><tr>{head}</tr></thead><tbody>"
            + "".join(body) + "</tbody></table></div>")


def readiness_script(counts: dict[str, str]) -> str:
    """The page's marks for headless checks, set on <body> once loaded: figures and figures decoded, the
    number of elements per CSS selector in `counts` (attribute -> selector), page width, clipped tables."""
    rows = "".join(f"  document.body.setAttribute({json.dumps(a)}, String(document.querySelectorAll({json.dumps(sel)}).length));\n"
                   for a, sel in counts.items())
    return ("<script>\n/* Readiness marks for headless checks: figures decoded, element counts, page width. */\n"
            'window.addEventListener("load", function () {\n'
            "  var imgs = Array.prototype.slice.call(document.images);\n"
            '  document.body.setAttribute("data-figures", String(imgs.length));\n'
            '  document.body.setAttribute("data-figures-decoded",\n'
            "    String(imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length));\n"
            + rows +
            '  document.body.setAttribute("data-scroll-width", String(document.documentElement.scrollWidth));\n'
            '  document.body.setAttribute("data-client-width", String(document.documentElement.clientWidth));\n'
            '  var wide = Array.prototype.slice.call(document.querySelectorAll(".scroll")).filter(function (d) {\n'
            "    return d.scrollWidth > d.clientWidth + 1; });\n"
            '  document.body.setAttribute("data-clipped-tables", String(wide.length));\n'
            "});\n</script>")


def to_html(result: ScoreResult) -> str:
    e = html.escape
    keys, stalls, head_text = design_summary(result)
    rows_html = "\n".join(
        "<tr>" + "".join(f"<td>{e(c)}</td>" for c in table_cells(r)) + "</tr>" for r in result.rows)
    head = "".join(f"<th>{e(h)}</th>" for h in TABLE_HEAD)
    inputs_html = "\n".join(
        f"<tr><td>{e(i.role)}</td><td class='path'>{e(i.path)}</td><td><code>{e(i.sha256)}</code></td><td>{i.n_rows}</td>"
        f"<td>{e(i.form)}</td><td>{i.n_phrases}</td><td>{i.n_participants}</td>"
        f"<td>{len(i.skipped_participants)}</td><td>{i.n_unusable_phrases}</td>"
        f"<td>{e(', '.join(f'{k}←{v}' for k, v in i.mapped.items()) or '—')}</td>"
        f"<td class='path'>{e('; '.join(f'{k}: {v}' for k, v in i.made_from.items() if v) or '—')}</td></tr>"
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
    keys_html = (_table(keys, "keys-table", {"error_rate": ".1%", "offset_x_mm": ".1f", "offset_y_mm": ".1f",
                                               "sd_x_mm": ".1f", "sd_y_mm": ".1f"})
                 if len(keys) else "<p id='keys-table'>The model traces have no touch coordinates.</p>")
    stalls_html = (_table(stalls, "stalls-table", {"iki_ms": ".0f"}) if len(stalls)
                   else "<p id='stalls-table'>No model phrase stalled (every character got a touch in time).</p>")
    vers = "".join(f"<tr><td>{e(k)}</td><td>{e(v)}</td></tr>" for k, v in versions().items())
    when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    derived_foot = f"<p class='derived'>{e(DERIVED_NOTE)}</p>" if any(r.users_std_derived for r in result.rows) else ""
    layout_name = getattr(result.layout, "name", "")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>vkbd score</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>
body{{font-family:sans-serif;max-width:1100px;margin:1.5em auto;padding:0 1em;color:#222}}
table{{border-collapse:collapse;margin:.5em 0 1em;font-size:.92em}}td,th{{border:1px solid #bbb;padding:.25em .5em;text-align:right}}
th{{background:#eee}}td:nth-child(-n+3){{text-align:left}}figure{{margin:1em 0}}img{{max-width:100%;height:auto}}
.scroll{{max-width:100%;overflow-x:auto}}.path,code{{word-break:break-all}}
#headline{{font-size:1.05em;line-height:1.45;background:#f6f6f0;padding:.6em .8em;border-left:4px solid #999}}
.derived{{font-size:.9em;color:#555}}code{{font-size:.85em}}
</style></head><body>
<h1>vkbd score: model against users</h1>
<p id="headline">{e(head_text)}</p>
<p>z = (model − users' mean) / users' std (Hetzel et al. 2021, eq. 7). Users' mean and std are taken
across participants (each participant's mean first); the model's mean over its phrases, with a 95 %
percentile-bootstrap interval. Percentile: share of participants whose mean is below the model's.</p>
<div class="scroll"><table id="score-table"><thead><tr>{head}</tr></thead><tbody>
{rows_html}
</tbody></table></div>
{derived_foot}
{warn_html}
<h2>Keys</h2>
<p>Per intended key of the model's touches on {e(layout_name)}: how often a touch aimed at it landed on another
key (and which), and the mean offset (x to the right, y away from the user) and spread (standard
deviation) of its touch points from the key centre, in mm. Sorted by errors.</p>
{keys_html}
<h2>Stalled phrases</h2>
<p>Phrases in which the model's hand stopped: each character without a touch costs the whole time limit,
so these phrases' IKI is not typing speed. The median beside the mean shows how much they weigh.</p>
{stalls_html}
<h2>Figures</h2>
{figs_html}
{refs_html}
<h2>Inputs</h2>
<div class="scroll"><table id="inputs-table"><thead><tr><th>role</th><th>file</th><th>sha256</th><th>rows</th><th>form</th>
<th>usable phrases</th><th>participants</th><th>skipped participants</th><th>unusable phrases</th><th>--map</th>
<th>made from</th></tr></thead>
<tbody>{inputs_html}</tbody></table></div>
<p>Layout: {e(layout_name)} <span class="path">{e(result.layout_file)}</span> (sha256 <code>{e(result.layout_sha256)}</code>)</p>
<h2>Versions</h2><table id="versions-table">{vers}</table>
<p class="path">{e(result.command)}</p><p>Generated {e(when)}.</p>
{readiness_script({'data-table-rows': '#score-table tbody tr', 'data-key-rows': '#keys-table tbody tr'})}
</body></html>
"""
