"""The `vkbd score` pipeline without I/O side effects: read, validate, pair conditions, score, draw.

Everything is computed in memory and returned; the CLI writes files only after this has succeeded,
so a bad input never leaves half an output behind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, field_validator

from vkbd.errors import VkbdError
from vkbd.score import references as refs
from vkbd.score.readers import Dataset, parse_map, read_dataset
from vkbd.score.stats import BootstrapConfig, MetricScore, score_against_reference, score_against_users

if TYPE_CHECKING:
    from vkbd.score.figures import FigureInput


NO_CONDITION = "(no condition)"


class ScoreConfig(BaseModel):
    """Options of one `vkbd score` run (validated before any file is read)."""

    model_config = ConfigDict(extra="forbid", protected_namespaces=())
    model_traces: Path
    users: Path | None = None
    users_format: Literal["auto", "keystrokes"] = "auto"
    users_condition: str | None = None
    references: list[str] = Field(default_factory=list)
    by: Literal["none", "condition"] = "none"
    mapping: list[str] = Field(default_factory=list)
    layout: Path | None = None
    bootstrap: int = Field(2000, ge=100, le=100_000)
    seed: int = 0
    figures: bool = True

    @field_validator("references")
    @classmethod
    def _unique(cls, v: list[str]) -> list[str]:
        if len(set(v)) != len(v):
            raise ValueError("each --reference may be given once")
        return v


@dataclass
class InputInfo:
    role: str
    path: str
    sha256: str
    n_rows: int
    form: str
    n_phrases: int
    n_participants: int
    skipped_participants: list[str]
    n_unusable_phrases: int
    mapped: dict[str, str]
    made_from: dict = field(default_factory=dict)  # a vkbd trace file's provenance columns
    n_invalid_phrases: int = 0  # left out by the readers' rules (vkbd.score.validate)


@dataclass
class ScoreResult:
    rows: list[MetricScore]
    inputs: list[InputInfo]
    warnings: list[str]
    figures: dict[str, tuple[str, bytes]] = field(default_factory=dict)
    references: list[refs.Reference] = field(default_factory=list)
    command: str = ""
    layout_file: str = ""
    layout_sha256: str = ""
    model_phrases: pd.DataFrame | None = None  # every usable model phrase (stalls, per-key table)
    model_touches: pd.DataFrame | None = None
    layout: object = None


def _info(ds: Dataset) -> InputInfo:
    return InputInfo(role=ds.role, path=str(ds.path), sha256=ds.sha256, n_rows=ds.n_rows, form=ds.form,
                     n_phrases=len(ds.phrases), n_participants=int(ds.phrases["participant"].nunique()),
                     skipped_participants=ds.skipped_participants, n_unusable_phrases=ds.n_unusable_phrases,
                     mapped=ds.mapped, made_from=dict(ds.provenance or {}), n_invalid_phrases=ds.n_invalid_phrases)


def _single_condition(ds: Dataset) -> str:
    """The one condition of a file, or an error naming them when it mixes conditions."""
    counts = ds.phrases["condition"].value_counts().sort_index()
    if len(counts) > 1:
        listed = ", ".join(f"{c or '(empty)'} ({n} phrases)" for c, n in counts.items())
        raise VkbdError(f"{ds.path}: mixed conditions: {listed}; pass --by condition to score each one")
    return str(counts.index[0])


def _subset(ds: Dataset, cond: str) -> tuple[pd.DataFrame, pd.DataFrame | None, pd.DataFrame | None]:
    p = ds.phrases[ds.phrases["condition"] == cond]
    t = ds.touches[ds.touches["condition"] == cond] if ds.touches is not None else None
    i = ds.intervals[ds.intervals["condition"] == cond] if ds.intervals is not None else None
    return p, t, i


def run_score(cfg: ScoreConfig, layout=None) -> ScoreResult:
    """Read both sides, pair them by condition, and compute the table (and the figures)."""
    references, mapping = _check_options(cfg)
    model, users, layout, layout_path = _read_inputs(cfg, mapping, layout)
    warnings = list(model.warnings) + (list(users.warnings) if users else [])
    pairs = _pair(cfg, model, users, references, warnings)
    rows, fig_inputs = _score(cfg, pairs, model, users)
    warnings += _row_warnings(rows) + _interval_warnings(rows)
    figures = {}
    if cfg.figures:
        from vkbd.score.figures import build_figures

        figures = build_figures(fig_inputs, layout)
    warnings += _stall_warnings(model)
    return _result(rows, warnings, figures, references, model, users, layout, layout_path)


# ---- the steps of run_score, in order ------------------------------------------------------------

def _check_options(cfg: ScoreConfig) -> tuple[list[refs.Reference], dict]:
    """The options' combinations, before any file is read; the references they name and the --map."""
    if cfg.users is None and not cfg.references:
        raise VkbdError("give the user data to compare with: --users USERS.csv, or --reference NAME "
                        f"(built in: {', '.join(refs.REFERENCES)})")
    if cfg.users is not None and cfg.references:
        raise VkbdError("--users and --reference exclude each other: score against one kind of user data")
    if cfg.mapping and cfg.users is None:
        raise VkbdError("--map renames columns of --users; there is no --users file")
    references = [refs.get_reference(n) for n in cfg.references]
    if len(references) > 1 and cfg.by != "condition":
        raise VkbdError("several --reference options need --by condition (each is matched to its condition)")
    return references, parse_map(cfg.mapping)


def _read_inputs(cfg: ScoreConfig, mapping: dict, layout) -> tuple[Dataset, Dataset | None, object, Path | None]:
    """The model traces (checked against their layout) and the user data; the layout and its file."""
    model = read_dataset(cfg.model_traces, "model")
    from vkbd.provenance import resolve_layout

    layout_path = resolve_layout(model.provenance, cfg.layout, model.path)
    if layout is None:
        layout = _load_layout(layout_path)
    from vkbd.score.validate import validate

    validate(model, layout)  # the layout's rule: the time and duration rules ran while reading
    users = (read_dataset(cfg.users, "users", mapping, form=cfg.users_format, condition=cfg.users_condition,
                          layout=layout) if cfg.users is not None else None)
    return model, users, layout, layout_path


Pair = tuple[str, "refs.Reference | None"]  # (model condition, its reference; None: scored against the users)


def _pair(cfg: ScoreConfig, model: Dataset, users: Dataset | None, references: list[refs.Reference],
          warnings: list[str]) -> list[Pair]:
    """The conditions to score, each with what it is scored against; what is left unpaired goes to `warnings`."""
    if cfg.by != "condition":
        return [_single_pair(model, users, references, warnings)]
    if not model.has_condition:
        raise VkbdError(f"{model.path}: --by condition, but the model traces have no condition column")
    if users is not None:
        return _user_pairs(model, users, warnings)
    return _reference_pairs(model, references, warnings)


def _user_pairs(model: Dataset, users: Dataset, warnings: list[str]) -> list[Pair]:
    if not users.has_condition:
        raise VkbdError(f"{users.path}: --by condition, but the user data has no condition column"
                        + (" (add one, or map one with --map condition=COLUMN)"))
    ucond = set(users.conditions())
    common = [c for c in model.conditions() if c in ucond]
    if not common:
        raise VkbdError(f"--by condition: no condition in common: model has "
                        f"{', '.join(model.conditions())}; users have {', '.join(sorted(ucond))}")
    for c in model.conditions():
        if c not in ucond:
            warnings.append(f"condition {c!r}: no user data; not scored")
    for c in sorted(ucond - set(model.conditions())):
        warnings.append(f"condition {c!r}: user data but no model traces; not scored")
    return [(c, None) for c in common]


def _reference_pairs(model: Dataset, references: list[refs.Reference], warnings: list[str]) -> list[Pair]:
    pairs: list[Pair] = []
    by_cond = {r.condition: r for r in references}
    for c in model.conditions():
        if c in by_cond:
            pairs.append((c, by_cond[c]))
        else:
            warnings.append(f"condition {c!r}: no --reference for it; not scored")
    for c, r in by_cond.items():
        if c not in model.conditions():
            warnings.append(f"--reference {r.name}: the model traces have no {c!r} phrases; not used")
    if not pairs:
        raise VkbdError(f"--by condition: the model traces' conditions ({', '.join(model.conditions())}) "
                        f"match none of the references' ({', '.join(r.condition for r in references)})")
    return pairs


def _single_pair(model: Dataset, users: Dataset | None, references: list[refs.Reference],
                 warnings: list[str]) -> Pair:
    """Without --by: the model's one condition against the users' one, or against the one reference."""
    mcond = _single_condition(model)
    if users is None:
        r = references[0]
        if model.has_condition and mcond != r.condition:
            warnings.append(f"comparing model condition {mcond!r} with reference {r.name} ({r.condition})")
        return mcond, r
    ucond = _single_condition(users)
    if model.has_condition and users.has_condition and mcond != ucond:
        warnings.append(f"comparing model condition {mcond!r} with user condition {ucond!r}")
    if model.has_condition and not users.has_condition:
        warnings.append(f"{users.path}: the user data has no condition (labelled '{NO_CONDITION}'); "
                        f"comparing it with model condition {mcond!r} (name it with --users-condition)")
    return mcond, None


def _score(cfg: ScoreConfig, pairs: list[Pair], model: Dataset,
           users: Dataset | None) -> tuple[list[MetricScore], list[FigureInput]]:
    """The metric rows of every pair, and what the figures draw of each."""
    bcfg = BootstrapConfig(n_resamples=cfg.bootstrap, seed=cfg.seed)
    rows: list[MetricScore] = []
    fig_inputs: list[FigureInput] = []
    for cond, ref in pairs:
        if ref is None:
            ucond = cond if cfg.by == "condition" else users.phrases["condition"].iloc[0]
            new_rows, fig_input = _against_users(cond, model, ucond, users, bcfg)
        else:
            new_rows, fig_input = _against_reference(cond, model, ref, bcfg)
        rows += new_rows
        fig_inputs.append(fig_input)
    return rows, fig_inputs


def _against_users(cond: str, model: Dataset, ucond: str, users: Dataset,
                   bcfg: BootstrapConfig) -> tuple[list[MetricScore], FigureInput]:
    """Model condition `cond` against the participants of user condition `ucond`."""
    from vkbd.score.figures import FigureInput  # matplotlib is only imported at this point

    mp, mt, mi = _subset(model, cond)
    up, ut, ui = _subset(users, ucond)
    label = "users" if ucond == cond else (f"users ({ucond})" if ucond else f"users {NO_CONDITION}")
    rows = score_against_users(cond, mp, up, bcfg)
    for r in rows:
        r.users_source = label
    return rows, FigureInput(condition=cond, model_phrases=mp, users_phrases=up, users_label=label,
                             model_intervals=mi, users_intervals=ui, model_touches=mt, users_touches=ut)


def _against_reference(cond: str, model: Dataset, ref: refs.Reference,
                       bcfg: BootstrapConfig) -> tuple[list[MetricScore], FigureInput]:
    """Model condition `cond` against a published reference: its means, and the stds derived from them."""
    from vkbd.score.figures import FigureInput

    mp, mt, mi = _subset(model, cond)
    return score_against_reference(cond, mp, ref, bcfg), FigureInput(
        condition=cond, model_phrases=mp, users_phrases=None, users_label=ref.name,
        reference_mean={k: m.mean for k, m in ref.metrics.items()},
        reference_std={k: m.std for k, m in ref.metrics.items()},
        model_intervals=mi, model_touches=mt)


def _row_warnings(rows: list[MetricScore]) -> list[str]:
    return [f"{r.condition or '(no condition)'} {r.label}: {r.note}" for r in rows
            if r.note and not r.users_std_derived]


def _interval_warnings(rows: list[MetricScore]) -> list[str]:
    """Per condition: intervals over too few model phrases to be quoted."""
    from vkbd.intervals import unreliable_note

    warnings = []
    for cond in dict.fromkeys(r.condition for r in rows):
        note = unreliable_note(max(r.n_model_phrases for r in rows if r.condition == cond))
        if note:
            warnings.append(f"{cond or NO_CONDITION}: model {note}")
    return warnings


def _stall_warnings(model: Dataset) -> list[str]:
    n_stalled = int((model.phrases["timeouts"] > 0).sum()) if "timeouts" in model.phrases.columns else 0
    if not n_stalled:
        return []
    return [f"{model.path}: {n_stalled} of {len(model.phrases)} model phrases stalled (characters "
            f"that got no touch within the time limit); their IKI is the time limit, not typing"]


def _result(rows: list[MetricScore], warnings: list[str], figures: dict, references: list[refs.Reference],
            model: Dataset, users: Dataset | None, layout, layout_path: Path | None) -> ScoreResult:
    """Everything the reports write, with where it came from (the inputs' and the layout's hashes)."""
    from vkbd.files import sha256_of
    from vkbd.paths import default_layout_path
    from vkbd.provenance import command_line

    lay_file = Path(layout_path or default_layout_path())
    return ScoreResult(rows=rows, inputs=[_info(model)] + ([_info(users)] if users else []), warnings=warnings,
                       figures=figures, references=references, command=command_line(),
                       layout_file=str(lay_file.resolve()), layout_sha256=sha256_of(lay_file),
                       model_phrases=model.phrases, model_touches=model.touches, layout=layout)


def _load_layout(path: Path | None):
    from vkbd.layout import load_layout
    from vkbd.paths import default_layout_path

    return load_layout(path or default_layout_path())


def fmt(v: float, digits: int = 4) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{v:.{digits}g}"
