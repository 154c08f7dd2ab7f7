"""Planning a sweep (variants, shards, manifest) and running its tasks on dask with retry and resume."""

from __future__ import annotations

import hashlib
import json
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from vkbd.errors import VkbdError
from vkbd.files import atomic_write, read_json
from vkbd.sweep.grid import GridPoint, ParamSpec, grid_points
from vkbd.sweep.store import ResultStore
from vkbd.sweep.variants import Variant, make_variant
from vkbd.sweep.worker import PolicyBlob, ShardTask, run_shard

MANIFEST = "sweep.json"
FORMAT = "vkbd-sweep/1"
ATTEMPTS = 2  # a failing task is tried once more, then reported with its error


@dataclass(frozen=True)
class SweepConfig:
    """Everything that defines a sweep's results (what --resume checks) plus how to run it."""

    layout: Path
    phrases: Path
    params: tuple[ParamSpec, ...]
    out_dir: Path
    condition: str = "mid-air"
    policy: Path | None = None
    repeats: int = 1
    hands: int = 2
    seed: int = 0
    shard_size: int = 8
    decoder_params: Path | None = None
    lowercase: bool = False
    skip_unsupported: bool = False
    resume: bool = False


@dataclass
class Plan:
    cfg: SweepConfig
    base_name: str
    phrases: list[str]
    points: list[GridPoint]
    variants: list[Variant]
    tasks: list[ShardTask]
    manifest: dict
    policy_name: str
    decoder_params: dict | None
    warnings: list[str] = field(default_factory=list)

    @property
    def param_names(self) -> list[str]:
        return [p.name for p in self.cfg.params]


def plan_sweep(cfg: SweepConfig) -> Plan:
    """Validate all inputs (before any cluster starts) and cut the work into shard tasks."""
    from vkbd.layout import load_layout
    from vkbd.model.compile import check_condition
    from vkbd.paths import shipped_policy_dir
    from vkbd.policy.io import load_policy
    from vkbd.simulate.options import check_counts
    from vkbd.simulate.phrases import read_phrases

    check_condition(cfg.condition)
    check_counts(cfg.hands, cfg.repeats, cfg.seed)
    if cfg.shard_size < 1:
        raise VkbdError(f"--shard-size: expected at least 1 phrase per task, got {cfg.shard_size}")
    base = load_layout(cfg.layout)  # only the variants have to be reachable (vkbd.sweep.variants)
    phrases, _, warnings = read_phrases(cfg.phrases, base, lowercase=cfg.lowercase,
                                        skip_unsupported=cfg.skip_unsupported)
    policy_dir = cfg.policy or shipped_policy_dir(cfg.condition)
    policy = load_policy(policy_dir, cfg.condition)
    blob = PolicyBlob.read(policy_dir)
    decoder_params = None
    if cfg.decoder_params is not None:
        from vkbd.decode.decoder import DecoderParams

        decoder_params = DecoderParams.load(cfg.decoder_params).model_dump()
    points = grid_points(list(cfg.params))
    variants = [make_variant(base, p) for p in points]
    shards = [list(range(i, min(i + cfg.shard_size, len(phrases)))) for i in range(0, len(phrases), cfg.shard_size)]
    tasks = []
    for v in variants:
        if not v.reachable:
            continue
        layout = v.layout.model_dump()
        for s, ids in enumerate(shards):
            tasks.append(ShardTask(task_id=f"p{v.point.index:04d}-s{s:03d}", point=v.point.index, shard=s,
                                   layout=layout, phrase_ids=tuple(ids), phrases=tuple(phrases[i] for i in ids),
                                   condition=cfg.condition, hands=cfg.hands, repeats=cfg.repeats,
                                   seed=cfg.seed * 10_007 + s, policy=blob, decoder_params=decoder_params))
    manifest = dict(format=FORMAT, layout=base.model_dump(mode="json"), phrases=phrases,
                    params={p.name: list(p.values) for p in cfg.params}, condition=cfg.condition, hands=cfg.hands,
                    repeats=cfg.repeats, seed=cfg.seed, shard_size=cfg.shard_size, policy_sha256=blob.sha256,
                    decoder_params=decoder_params)
    return Plan(cfg, base.name, phrases, points, variants, tasks, manifest, policy.name, decoder_params, warnings)


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


def open_output(plan: Plan) -> dict[str, dict]:
    """Create the output dir (or check it for --resume); returns the finished records to keep."""
    out = plan.cfg.out_dir
    store = ResultStore(out)
    manifest_path = out / MANIFEST
    if not plan.cfg.resume:
        if manifest_path.exists() or store.path.exists():
            raise VkbdError(f"-o {out}: already holds a sweep ({MANIFEST}); pass --resume to continue it, "
                            "or choose another directory")
        with atomic_write(manifest_path) as fh:
            json.dump(plan.manifest, fh, indent=1)
            fh.write("\n")
        return {}
    if not manifest_path.is_file():
        raise VkbdError(f"--resume: {out} holds no sweep to resume (no {MANIFEST})")
    old = read_json(manifest_path, "sweep manifest (--resume)")
    differ = [k for k in plan.manifest if _digest(old.get(k)) != _digest(plan.manifest[k])]
    if differ:
        raise VkbdError(f"--resume: {out} was a different sweep ({', '.join(differ)} differ{'s' if len(differ) == 1 else ''}); "
                        "use the same arguments, or another -o directory")
    valid = {t.task_id for t in plan.tasks}
    records = {k: r for k, r in store.load().items() if k in valid and r.get("status") == "ok"}
    store.compact(records)  # drops a line cut short by a kill, and failed records (they run again)
    return records


def execute(client, items: list[tuple[str, Any]], fn: Callable, on_done: Callable, attempts: int = ATTEMPTS,
            on_retry: Callable | None = None) -> None:
    """Run `fn(arg)` for each (task id, arg) on the cluster; results arrive as they finish.

    An attempt that raises (or whose worker dies more often than the scheduler's allowed-failures) is
    resubmitted until `attempts` are used; then `on_done(task_id, attempt, None, error)` reports it.
    A worker dying mid-task is first handled by dask itself, which reschedules the task elsewhere.
    """
    from distributed import as_completed

    run = uuid.uuid4().hex[:8]
    pending: dict[str, tuple[str, Any, int]] = {}

    def submit(task_id: str, arg: Any, attempt: int):
        fut = client.submit(fn, arg, key=f"vkbd-sweep-{run}-{task_id}-try{attempt}", pure=False)
        pending[fut.key] = (task_id, arg, attempt)
        return fut

    stream = as_completed([submit(tid, arg, 1) for tid, arg in items])
    for fut in stream:
        task_id, arg, attempt = pending.pop(fut.key)
        try:
            result, error = fut.result(), None
        except (KeyboardInterrupt, SystemExit):
            raise
        except BaseException as exc:  # noqa: BLE001 - any task error is reported, never lost
            result, error = None, exc
        fut.release()
        if error is not None and attempt < attempts:
            if on_retry is not None:
                on_retry(task_id, attempt, error)
            stream.add(submit(task_id, arg, attempt + 1))
            continue
        on_done(task_id, attempt, result, error)


def describe_error(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[-1] if text else ''}".rstrip(": ")


def run_tasks(client, plan: Plan, records: dict[str, dict], progress: Callable[[str], None] | None = None,
              on_retry: Callable | None = None) -> dict[str, dict]:
    """Run the tasks without a finished record; each result is appended to results.jsonl as it arrives."""
    store = ResultStore(plan.cfg.out_dir)
    todo = [(t.task_id, t) for t in plan.tasks if t.task_id not in records]
    by_id = {t.task_id: t for t in plan.tasks}

    def done(task_id: str, attempt: int, result: dict | None, error: BaseException | None) -> None:
        t = by_id[task_id]
        if error is None:
            rec = dict(result, status="ok", attempts=attempt)
        else:
            rec = dict(task=task_id, point=t.point, shard=t.shard, status="failed", attempts=attempt,
                       error=describe_error(error))
        store.append(rec)
        records[task_id] = rec
        if progress is not None:
            progress(task_id)

    execute(client, todo, run_shard, done, on_retry=on_retry)
    return records
