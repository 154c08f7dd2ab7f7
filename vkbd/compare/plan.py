"""Planning a comparison: keyboards, the phrases all of them can type (and why the others are left out),
one policy per condition, and the simulation tasks. Every input is checked here, before any cluster starts."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from vkbd.errors import VkbdError
from vkbd.layout.schema import Layout
from vkbd.compare.worker import CompareTask
from vkbd.sweep.worker import PolicyBlob

CONDITIONS = {"mid-air": ["mid-air"], "surface": ["surface"], "both": ["mid-air", "surface"]}


@dataclass(frozen=True)
class Keyboard:
    """One compared keyboard: its label in every output (the layout's name, else its file name when two
    keyboards share a name), file and layout."""

    label: str
    path: Path
    layout: Layout


@dataclass(frozen=True)
class CompareConfig:
    layouts: tuple[Path, ...]
    phrases: Path
    condition: str = "mid-air"
    policies: tuple[Path, ...] = ()
    repeats: int = 1
    hands: int = 2
    seed: int = 0
    lowercase: bool = False
    shard_size: int = 32
    bootstrap: int = 2000


@dataclass
class Plan:
    cfg: CompareConfig
    keyboards: list[Keyboard]
    conditions: list[str]
    policy_dirs: dict[str, Path]  # condition -> policy directory
    policies: dict[str, object]  # condition -> LoadedPolicy
    phrases: dict[int, str]  # phrase_id (index among the file's non-blank lines) -> phrase, compared ones
    lines: dict[int, int]  # phrase_id -> line number in the file, compared ones
    excluded: list[dict]  # phrase_id, line, phrase, reason
    notes: list[str]
    tasks: list[CompareTask] = field(default_factory=list)


def keyboard_labels(layouts: list[tuple[Path, Layout]]) -> list[str]:
    """Layout names; where two share one, file names; where those clash too, numbered."""
    names = [lay.name for _, lay in layouts]
    labels = [n if names.count(n) == 1 else p.stem for (p, _), n in zip(layouts, names)]
    return [lab if labels.count(lab) == 1 else f"{lab}#{i + 1}" for i, lab in enumerate(labels)]


def _chars(chars: set[str]) -> str:
    return ", ".join(repr("space" if c == " " else c) for c in sorted(chars))


def select_phrases(path: Path, keyboards: list[Keyboard], lowercase: bool):
    """(compared phrases by id, their line numbers, excluded phrases with their reason, notes on the
    character sets)."""
    from vkbd.simulate.phrases import phrase_lines

    lines = phrase_lines(path, lowercase)
    if not lines:
        raise VkbdError(f"{path}: no phrases to compare (the file is empty)")
    compared, where, excluded = {}, {}, []
    typable = {kb.label: 0 for kb in keyboards}
    for pid, (line, phrase) in enumerate(lines):
        missing = {kb.label: {c for c in phrase if c not in kb.layout.chars} for kb in keyboards}
        for label, m in missing.items():
            typable[label] += not m
        if not any(missing.values()):
            compared[pid], where[pid] = phrase, line
            continue
        reason = "; ".join(f"{label} cannot type {_chars(m)}" for label, m in missing.items() if m)
        excluded.append(dict(phrase_id=pid, line=line, phrase=phrase, reason=reason))
    if not compared:
        hint = " (try --lowercase)" if not lowercase and any(p != p.lower() for _, p in lines) else ""
        if not any(typable.values()):
            first = excluded[0]
            raise VkbdError(f"{path}: no keyboard can type any of its {len(lines)} phrase(s) (line {first['line']}: "
                            f"{first['reason']}){hint}")
        counts = ", ".join(f"{label} {n}" for label, n in typable.items())
        raise VkbdError(f"{path}: no phrase that every keyboard can type (phrases each can type: {counts}){hint}")
    notes = []
    sets = {kb.label: kb.layout.chars for kb in keyboards}
    common = set.intersection(*sets.values())
    if any(s != common for s in sets.values()):
        extra = "; ".join(f"{label} also has {_chars(s - common)}" for label, s in sets.items() if s - common)
        shared_keys = set.intersection(*(set(kb.layout.labels) for kb in keyboards))
        notes.append(f"the keyboards' character sets differ ({extra}): compared are the {len(compared)} phrase(s) "
                     f"made only of the {len(common)} characters all of them have, and the per-key error rates of "
                     f"the {len(shared_keys)} keys they share")
    return compared, where, excluded, notes


def _policies(cfg: CompareConfig, conditions: list[str]) -> tuple[dict[str, Path], dict[str, object]]:
    """The policy of each condition: a --policy trained for it, else the shipped one."""
    from vkbd.paths import shipped_policy_dir
    from vkbd.policy.io import load_policy

    given: dict[str, Path] = {}
    for d in cfg.policies:
        trained_for = load_policy(d).metadata["condition"]
        if trained_for not in conditions:
            raise VkbdError(f"--policy {d}: policy was trained for condition '{trained_for}', not "
                            f"{' or '.join(repr(c) for c in conditions)} (--condition {cfg.condition})")
        if trained_for in given:
            raise VkbdError(f"--policy {d}: a second policy for condition '{trained_for}' (the first: {given[trained_for]})")
        given[trained_for] = Path(d)
    dirs = {c: given.get(c, shipped_policy_dir(c)) for c in conditions}
    return dirs, {c: load_policy(d, c) for c, d in dirs.items()}


def plan_compare(cfg: CompareConfig) -> Plan:
    from vkbd.layout import load_layout
    from vkbd.simulate.options import check_counts

    if cfg.condition not in CONDITIONS:
        raise VkbdError(f"--condition: unknown condition {cfg.condition!r}; use one of {', '.join(CONDITIONS)}")
    check_counts(cfg.hands, cfg.repeats, cfg.seed)
    if len(cfg.layouts) < 2:
        raise VkbdError("give at least two layouts to compare (A.json B.json [C.json …] PHRASES)")
    if cfg.shard_size < 1:
        raise VkbdError(f"--shard-size: expected at least 1 phrase per task, got {cfg.shard_size}")
    if cfg.bootstrap < 100:
        raise VkbdError(f"--bootstrap: expected at least 100 resamples, got {cfg.bootstrap}")
    loaded = [(Path(p), load_layout(p)) for p in cfg.layouts]  # every problem, one line each; reach checked
    keyboards = [Keyboard(label, p, lay) for label, (p, lay) in zip(keyboard_labels(loaded), loaded)]
    phrases, lines, excluded, notes = select_phrases(cfg.phrases, keyboards, cfg.lowercase)
    conditions = CONDITIONS[cfg.condition]
    policy_dirs, policies = _policies(cfg, conditions)
    plan = Plan(cfg, keyboards, conditions, policy_dirs, policies, phrases, lines, excluded, notes)
    ids = sorted(phrases)
    shards = [ids[i:i + cfg.shard_size] for i in range(0, len(ids), cfg.shard_size)]
    for condition in conditions:
        blob = PolicyBlob.read(policy_dirs[condition])
        for k, kb in enumerate(keyboards):
            layout = kb.layout.model_dump()
            for s, shard in enumerate(shards):
                items = tuple((pid, r, phrases[pid]) for r in range(cfg.repeats) for pid in shard)
                plan.tasks.append(CompareTask(task_id=f"{condition}-k{k}-s{s:03d}", condition=condition, keyboard=k,
                                              layout=layout, items=items, hands=cfg.hands, seed=cfg.seed,
                                              policy=blob))
    return plan

