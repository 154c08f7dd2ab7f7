"""Outputs of `vkbd compare`: per-phrase paired results (CSV, with the traces' provenance columns),
summary and per-key tables (CSV), everything in one JSON, and one self-contained HTML page.

All renderers return text or bytes; the CLI writes them only once every output is built.
"""

from __future__ import annotations

import base64
import html
import json
import math
from datetime import datetime, timezone

import pandas as pd

from vkbd import provenance
from vkbd.compare.analysis import METRICS, Comparison, signed
from vkbd.files import sha256_of
from vkbd.score.report import readiness_script, versions


def provenances(cmp: Comparison) -> dict[tuple[str, str], dict]:
    """(keyboard, condition) -> the provenance a `vkbd simulate` of that keyboard would record."""
    plan = cmp.plan
    return {(kb.label, c): provenance.for_simulation(kb.path, kb.layout.name, plan.policies[c], plan.cfg.seed)
            for kb in plan.keyboards for c in plan.conditions}


def phrases_csv(cmp: Comparison, prov: dict) -> str:
    df = cmp.phrases.copy()
    keys = list(zip(df.keyboard, df.condition))
    for col in provenance.COLUMNS:
        df[col] = [prov[k][col] for k in keys]
    return df.to_csv(index=False)


def _records(df: pd.DataFrame) -> list[dict]:
    return [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}
            for row in json.loads(df.to_json(orient="records"))]


def to_json(cmp: Comparison, prov: dict) -> str:
    plan = cmp.plan
    cfg = plan.cfg
    doc = {
        "verdicts": cmp.verdicts,
        "notes": plan.notes,
        "keyboards": [dict(label=kb.label, name=kb.layout.name, file=str(kb.path.resolve()),
                           sha256=sha256_of(kb.path), baseline=i == 0) for i, kb in enumerate(plan.keyboards)],
        "provenance": [dict(keyboard=k, condition=c, **p) for (k, c), p in prov.items()],
        "phrases_file": dict(path=str(cfg.phrases.resolve()), sha256=sha256_of(cfg.phrases),
                             compared=len(plan.phrases), excluded=len(plan.excluded)),
        "settings": dict(conditions=plan.conditions, repeats=cfg.repeats, hands=cfg.hands, seed=cfg.seed,
                         lowercase=cfg.lowercase, bootstrap_resamples=cfg.bootstrap,
                         policies={c: str(d) for c, d in plan.policy_dirs.items()}),
        "summary": _records(cmp.summary),
        "keys": _records(cmp.keys),
        "excluded_phrases": cmp.excluded,
        "failed_tasks": cmp.failures,
        "versions": versions(),
        "command": provenance.command_line(),
    }
    return json.dumps(doc, indent=2, ensure_ascii=False) + "\n"


def summary_cells(r) -> list[str]:
    """One summary row as text, the same in the terminal and in the HTML page."""
    m = METRICS[r.metric]
    d = m.digits

    def num(v):
        return "n/a" if not math.isfinite(v) else f"{v:.{d}f}"

    def ci(lo, hi):
        return "n/a" if not math.isfinite(lo) else f"[{signed(lo, d)}, {signed(hi, d)}]"

    return [r.condition, f"{r.keyboard} − {r.baseline}", m.label + (f" [{m.unit.strip()}]" if m.unit else ""),
            num(r.baseline_mean), num(r.mean), signed(r.difference, d), ci(r.ci_low, r.ci_high),
            ci(r.unpaired_ci_low, r.unpaired_ci_high), str(r.n_phrases), r.finding]


SUMMARY_HEAD = ["condition", "keyboards", "metric", "first", "other", "difference", "paired 95 % CI",
                "unpaired 95 % CI", "phrases", "finding"]


def _table(table_id: str, head: list[str], rows: list[list[str]]) -> str:
    e = html.escape
    h = "".join(f"<th>{e(c)}</th>" for c in head)
    b = "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<div class='scroll'><table id='{table_id}'><thead><tr>{h}</tr></thead><tbody>{b}</tbody></table></div>"


def _pct(v: float) -> str:
    return "n/a" if not math.isfinite(v) else f"{100 * v:.1f} %"


def to_html(cmp: Comparison, prov: dict, figures: dict[str, tuple[str, bytes]]) -> str:
    e = html.escape
    plan = cmp.plan
    base = plan.keyboards[0].label
    verdicts = "".join(f"<li>{e(v)}</li>" for v in cmp.verdicts)
    notes = "".join(f"<p class='note'>{e(n)}</p>" for n in plan.notes)
    summary = _table("summary-table", SUMMARY_HEAD, [summary_cells(r) for r in cmp.summary.itertuples()])
    k = cmp.keys
    key_rows = [[r.condition, r.keyboard, r.key, f"{r.baseline_errors}/{r.baseline_touches}", _pct(r.baseline_error_rate),
                 f"{r.errors}/{r.touches}", _pct(r.error_rate), signed(r.difference_pt, 1),
                 "n/a" if not math.isfinite(r.ci_low) else f"[{signed(r.ci_low, 1)}, {signed(r.ci_high, 1)}]", r.finding]
                for r in k.itertuples()]
    keys = _table("keys-table", ["condition", "keyboard", "key", f"errors {base}", f"rate {base}", "errors",
                                 "rate", "difference [pt]", "paired 95 % CI", "finding"], key_rows)
    excl_rows = [[str(x["condition"]), str(x["line"]), x["phrase"], x["reason"]] for x in cmp.excluded]
    excluded = (_table("excluded-table", ["condition", "line", "phrase", "reason"], excl_rows) if excl_rows
                else "<p id='excluded-table'>None: every keyboard typed every phrase.</p>")
    kb_rows = [[kb.label, kb.layout.name, str(kb.path.resolve()), sha256_of(kb.path), c, prov[(kb.label, c)]["policy"],
                prov[(kb.label, c)]["arm_id"]] for kb in plan.keyboards for c in plan.conditions]
    keyboards = _table("keyboards-table", ["keyboard", "layout", "file", "sha256", "condition", "policy", "arm"],
                       kb_rows)
    figs = "\n".join(f"<figure><img alt='{e(name)}' src='data:image/png;base64,{base64.b64encode(png).decode()}'>"
                     f"<figcaption>{e(caption)}</figcaption></figure>" for name, (caption, png) in figures.items())
    vers = "".join(f"<tr><td>{e(a)}</td><td>{e(b)}</td></tr>" for a, b in versions().items())
    when = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cfg = plan.cfg
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>vkbd compare</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>
body{{font-family:sans-serif;max-width:1100px;margin:1.5em auto;padding:0 1em;color:#222}}
table{{border-collapse:collapse;margin:.5em 0 1em;font-size:.9em}}td,th{{border:1px solid #bbb;padding:.25em .5em;text-align:right}}
th{{background:#eee}}td:nth-child(-n+3){{text-align:left}}figure{{margin:1em 0}}img{{max-width:100%;height:auto}}
.scroll{{max-width:100%;overflow-x:auto}}#keyboards-table td,#excluded-table td{{text-align:left}}
#keyboards-table td:nth-child(3),#keyboards-table td:nth-child(4),.path{{word-break:break-all}}
#verdicts li{{margin:.3em 0;line-height:1.4}}#verdicts{{background:#f6f6f0;padding:.6em .8em .6em 2em;border-left:4px solid #999}}
.note{{background:#fff6e0;padding:.4em .8em;border-left:4px solid #e0a000}}
</style></head><body>
<h1>vkbd compare: {e(", ".join(kb.label for kb in plan.keyboards[1:]))} against {e(base)}</h1>
<ul id="verdicts">{verdicts}</ul>
{notes}
<p>Every keyboard typed the same {len(plan.phrases)} phrase(s) × {cfg.repeats} repeat(s) with the same random
streams per keystroke (common random numbers), {cfg.hands} hand(s), seed {cfg.seed}. A difference is the other
keyboard minus {e(base)} on the same phrase and repeat, averaged; its 95 % interval is a percentile bootstrap
over phrases ({cfg.bootstrap} resamples) that draws the same phrases for both keyboards (paired). The
unpaired interval resamples each keyboard's phrases on its own, as two separate runs would be summarised.
"no difference": the paired interval contains 0. CER and stalls (phrases in which a character got no
touch within the time limit) are in percentage points.</p>
{summary}
<h2>Figures</h2>
{figs}
<h2>Keys</h2>
<p>Per key both keyboards have: touches aimed at it that landed on another key, on {e(base)} and on the other
keyboard, and the difference with its paired 95 % interval. With many keys, a few intervals exclude 0 by
chance.</p>
{keys}
<h2>Phrases not compared</h2>
<p>{len(cmp.excluded)} phrase(s); only phrases that every keyboard can type (and typed) are compared.</p>
{excluded}
<h2>Keyboards and provenance</h2>
{keyboards}
<p class="path">phrases: {e(str(cfg.phrases.resolve()))} (sha256 <code>{e(sha256_of(cfg.phrases))}</code>)</p>
<h2>Versions</h2><table id="versions-table">{vers}</table>
<p class="path">{e(provenance.command_line())}</p><p>Generated {e(when)}.</p>
{readiness_script({'data-summary-rows': '#summary-table tbody tr', 'data-verdicts': '#verdicts li'})}
</body></html>
"""
