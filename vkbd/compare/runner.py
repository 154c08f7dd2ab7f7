"""Running a comparison's tasks on dask (the sweep's executor: retried once, then reported)."""

from __future__ import annotations

from typing import Callable

from vkbd.compare.plan import Plan
from vkbd.compare.worker import run_compare_task


def run_plan(client, plan: Plan, progress: Callable[[int], None] | None = None,
             on_retry: Callable | None = None) -> tuple[list[dict], list[dict]]:
    """(results of the finished tasks, failures: task, condition, keyboard, phrase ids, error)."""
    from vkbd.sweep.runner import describe_error, execute

    by_id = {t.task_id: t for t in plan.tasks}
    results, failures = [], []

    def done(task_id: str, attempt: int, result: dict | None, error: BaseException | None) -> None:
        t = by_id[task_id]
        if error is None:
            results.append(result)
        else:
            failures.append(dict(task=task_id, condition=t.condition, keyboard=t.keyboard, attempts=attempt,
                                 phrase_ids=sorted({pid for pid, _, _ in t.items}), error=describe_error(error)))
        if progress is not None:
            progress(len(t.items))

    execute(client, [(t.task_id, t) for t in plan.tasks], run_compare_task, done, on_retry=on_retry)
    return results, failures
